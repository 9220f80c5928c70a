"""Simulate any list of rollout jobs into a directory of MCAP shards plus an index, resumably.

    from quad.store.shards import simulate_jobs
    result = simulate_jobs(params, jobs, out_dir, spec=ExecutorSpec("local", workers=2), shard_size=50)
    result.index      # polars DataFrame, INDEX_SCHEMA (quad.store.rollout_jobs), one row per job
    result.summary    # JobsSummary: counts (ok, fell, error, kept, simulated, corrupt, resized, retried)
    result.timing     # [{shard, rollouts, wall_s, host}] of the shards simulated now (measurements)

``jobs`` are :class:`~quad.store.rollout_jobs.RolloutJob` (unique ids). Job ``i`` goes to
shard ``i // shard_size`` (``shard-NNNNN.mcap``), so the layout depends only on the ids, never
on the executor, the worker count or the order things finish; the same jobs and params give
byte-identical shards and index. The function may be called again and again on the same
directory with a growing job list (a tuner's ask/tell batches): finished shards are kept, and
only shards with jobs not simulated yet are (re)simulated. What it does, in order:

1. takes the directory's lock (quad.store.lock: a second run fails at once naming the
   holder; a stale lock of a dead process is taken over with a message);
2. verifies every kept shard in full against the sha256 recorded in ``shards.json`` when it
   was written (written before the shard got its final name, so a final name without a matching
   hash is never a finished shard): a shard that fails (flipped bytes, truncated, not in the
   manifest) is moved aside as ``NAME.corrupt`` and simulated again, and counted;
3. checks that each kept shard belongs to this request: simulated by this code (the manifest's
   :func:`~quad.store.rollout_jobs.code_fingerprint`), fingerprint of the params and robot files
   (:func:`~quad.store.rollout_jobs.rollout_fingerprint`) equal, and every rollout in it the
   same job as asked (Q, command, seed, duration). A mismatch stops the run with one line
   naming the shard (:class:`CollectionError`), nothing touched. A shard that holds other ids
   than now asked for its range (the tail of an earlier, shorter or longer list) is
   re-simulated whole (deterministic: its rollouts come out the same, so the bytes depend on
   the jobs only, never on the history) and counted ``resized``; shards whose ids are not asked
   for at all are left alone and left out of the returned index;
4. removes leftover temporary files of its own pattern (``shard-NNNNN.mcap.<pid>.partial``,
   ``index.parquet.<pid>.partial``, ``shards.json.<pid>.partial``) whose writer is dead,
   only now that the directory is accepted; anything else (a foreign ``.partial``) stays;
5. simulates the missing shards on the executor (quad.parallel: local pool or Ray; workers
   return the MCAP bytes, a worker that dies has its shard retried); the driver writes each as
   ``NAME.<pid>.partial``, records its hash, renames it. SIGINT/SIGTERM keep every finished
   shard (a line says how many; the caller reports the interruption itself, a stage script in
   quad.stage); storing a shard and writing the index are not cut in two by a stage's
   signal (quad.stage.deferred_interrupts); calling again finishes the rest;
6. writes ``index.parquet`` (one row per asked job, sorted by id) and returns it.

Wall times and hosts are returned (``timing``), never written into the shards or the index.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import polars as pl

from quad.config import Params
from quad.parallel import ExecutorSpec, RunStats, run_tasks
from quad.recording.mcap_log import RecordingError, list_rollouts
from quad.sim.rollout import rollout
from quad.stage import deferred_interrupts
from quad.store.io import (
    DATA_MAX_BYTES,
    InputFileError,
    input_sha256,
    read_input_bytes,
    write_bytes_atomic,
    write_parquet_atomic,
)
from quad.store.lock import DirectoryLock
from quad.store.rollout_jobs import (
    RolloutJob,
    RolloutMeta,
    ShardOutput,
    ShardTask,
    code_fingerprint,
    index_frame,
    rollout_fingerprint,
    simulate_shard,
)

INDEX_NAME = "index.parquet"
MANIFEST_NAME = "shards.json"
OUTPUT_MANIFEST_NAME = "manifest.json"
"""A finished collection's own manifest: size and sha256 of every shard and of the index (written by
quad.study.collect, verified by quad.study.dataset before it reads anything)."""
OUTPUT_MANIFEST_FORMAT = "quad-rollouts/1"
"""Its format tag; a reader refuses any other."""
MANIFEST_MAX_BYTES = 1 << 26
"""The bound on shards.json (a hash per shard: a few hundred kB at paper scale)."""
SHARD_RE = re.compile(r"^shard-(\d{5,})\.mcap$")
OWN_PARTIAL_RE = re.compile(r"^(shard-\d{5,}\.mcap|index\.parquet|shards\.json)\.(\d+)\.partial$")


class CollectionError(ValueError):
    """The directory holds something this request cannot reuse (named in the message)."""


def shard_name(index: int) -> str:
    return f"shard-{index:05d}.mcap"


@dataclasses.dataclass(frozen=True)
class JobsSummary:
    rollouts: int
    ok: int
    fell: int
    error: int
    shards_kept: int
    shards_simulated: int
    shards_corrupt: int
    shards_resized: int
    retried: int


@dataclasses.dataclass(frozen=True)
class SimulatedJobs:
    index: pl.DataFrame
    summary: JobsSummary
    timing: list[dict]


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def simulate_jobs(params: Params, jobs: Sequence[RolloutJob], out_dir: str | Path, *, spec: ExecutorSpec,
                  shard_size: int, rollout_fn: Callable = rollout, log: Callable[[str], None] | None = None,
                  stage: str = "collect") -> SimulatedJobs:
    """Simulate the jobs not simulated yet into out_dir; the index of all of them (module docstring)."""
    log = log or _stderr
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    groups = _group(jobs, shard_size)
    fp = rollout_fingerprint(params)
    with DirectoryLock(out_dir, stage=stage, log=log):
        manifest = _read_manifest(out_dir, shard_size, code_fingerprint())
        kept, corrupt, resized = _accept(out_dir, groups, fp, manifest, log, stage)
        _remove_own_partials(out_dir, log, stage)
        todo = sorted(k for k in groups if k not in kept)
        tasks = [ShardTask(shard_name(k), groups[k], params, fp, rollout_fn) for k in todo]
        n_todo = sum(len(groups[k]) for k in todo)
        log(f"{stage}: {len(jobs)} rollouts in {len(groups)} shards of {shard_size}; {len(kept)} shards kept, "
            f"{len(todo)} to simulate ({n_todo} rollouts) on {spec.kind} ({spec.workers or 'all'} workers)")
        timing: list[dict] = []
        start = time.perf_counter()

        def on_done(i: int, out: ShardOutput) -> None:
            with deferred_interrupts():         # a shard is stored whole or not at all
                _store(out_dir, out, manifest, shard_size)
            timing.append({"shard": out.name, "rollouts": len(out.statuses), "wall_s": out.wall_s, "host": out.host})
            done = sum(t["rollouts"] for t in timing)
            rate = done / max(time.perf_counter() - start, 1e-9)
            eta = (n_todo - done) / rate if rate > 0 else float("inf")
            log(f"{stage}: {out.name} ({out.statuses.count('fell')} fell, {out.statuses.count('error')} error) on "
                f"{out.host} | {len(timing)}/{len(todo)} shards, {done}/{n_todo} rollouts, {rate:.1f} rollouts/s, "
                f"ETA {_hms(eta)}")

        try:
            with _sigterm_as_interrupt():
                stats = run_tasks(simulate_shard, tasks, _with_connect_timeout(spec, params), on_done)
        except KeyboardInterrupt:               # the caller (run_stage) prints the one "interrupted" line
            log(f"{stage}: stopping; {len(kept) + len(timing)}/{len(groups)} finished shards are kept in "
                f"{out_dir}. Run the same command again to simulate only the missing ones.")
            raise
        index = _index(out_dir, groups)
        with deferred_interrupts():
            write_parquet_atomic(index, out_dir / INDEX_NAME)
    summary = _summary(index, len(kept), len(todo), len(corrupt), len(resized), stats)
    return SimulatedJobs(index, summary, timing)


def _group(jobs: Sequence[RolloutJob], shard_size: int) -> dict[int, tuple[RolloutJob, ...]]:
    groups: dict[int, list[RolloutJob]] = {}
    seen: set[int] = set()
    for job in jobs:
        if job.rollout_id in seen:
            raise ValueError(f"rollout id {job.rollout_id} asked for twice")
        seen.add(job.rollout_id)
        groups.setdefault(job.rollout_id // shard_size, []).append(job)
    return {k: tuple(sorted(g, key=lambda j: j.rollout_id)) for k, g in sorted(groups.items())}


def _read_manifest(out_dir: Path, shard_size: int, code: str) -> dict:
    """The folder's shards.json (a new one when there is none); ``code``: this code's fingerprint,
    which the folder's shards must have been simulated by (a shard records the params, not the code)."""
    path = out_dir / MANIFEST_NAME
    if not os.path.lexists(path):
        return {"shard_size": shard_size, "code": code, "shards": {}}
    try:
        manifest = json.loads(read_input_bytes(path, what="shard manifest", max_bytes=MANIFEST_MAX_BYTES))
        if not isinstance(manifest.get("shards"), dict):
            raise TypeError("no shards")
    except InputFileError as exc:
        raise CollectionError(f"{exc}; move it away") from None
    except (ValueError, TypeError, AttributeError):
        raise CollectionError(f"{path}: not a shard manifest of this project; move it away") from None
    except RecursionError:
        raise CollectionError(f"{path}: JSON nested too deep for a shard manifest; move it away") from None
    if manifest["shards"] and manifest.get("code") != code:
        raise CollectionError(f"{out_dir}: shards simulated by other code (code fingerprint {manifest.get('code')} "
                              f"!= {code}); use another directory, or restore that code")
    manifest["code"] = code
    if manifest.get("shard_size") != shard_size:
        raise CollectionError(f"{out_dir}: shards of {manifest.get('shard_size')} rollouts, asked for {shard_size}; "
                              "use another directory")
    return manifest


def _write_manifest(out_dir: Path, manifest: dict) -> None:
    text = json.dumps({"shard_size": manifest["shard_size"], "code": manifest["code"],
                       "shards": dict(sorted(manifest["shards"].items()))},
                      indent=1, sort_keys=True) + "\n"
    write_bytes_atomic(out_dir / MANIFEST_NAME, text.encode())


def _store(out_dir: Path, out: ShardOutput, manifest: dict, shard_size: int) -> None:
    """Write a simulated shard: its hash into the manifest first, then the file under its final name."""
    manifest["shards"][out.name] = {"sha256": hashlib.sha256(out.mcap).hexdigest(), "rollouts": len(out.statuses)}
    _write_manifest(out_dir, manifest)
    write_bytes_atomic(out_dir / out.name, out.mcap)


def _accept(out_dir: Path, groups: dict[int, tuple[RolloutJob, ...]], fp: str, manifest: dict,
            log: Callable[[str], None], stage: str) -> tuple[set[int], list[str], list[str]]:
    """The shards to keep; corrupt ones moved aside, superseded tails removed. Raises on a conflict."""
    kept, corrupt, resized = set(), [], []
    checks, bad = [], []
    for path in sorted(out_dir.glob("*.mcap")):
        match = SHARD_RE.match(path.name)
        if match is None:
            raise CollectionError(f"{path}: not a shard name of this directory (shard-NNNNN.mcap); move it away")
        k = int(match.group(1))
        entry = manifest["shards"].get(path.name)
        problem = None
        if entry is None:
            problem = "no hash recorded for it (not written by a finished run)"
        else:
            try:
                if input_sha256(path, what="shard", max_bytes=DATA_MAX_BYTES) != entry["sha256"]:
                    problem = "content differs from the hash recorded when it was written"
            except InputFileError as exc:
                problem = exc.reason
        if problem is None:
            try:
                metas = {rid: RolloutMeta.from_record(m) for rid, m in list_rollouts(path).items()}
            except (RecordingError, KeyError, TypeError, ValueError) as exc:
                problem = str(exc)
        if problem is not None:
            bad.append((path, problem))
            continue
        checks.append((k, path, metas))
    for k, path, metas in checks:               # conflicts are checked before anything else is changed
        fps = {m.fingerprint for m in metas.values()}
        if fps != {fp}:
            raise CollectionError(f"{path}: simulated under other parameters or robot files (fingerprint "
                                  f"{sorted(fps)} != {fp}); use another directory, or restore them")
        asked = {job.rollout_id: job for job in groups.get(k, ())}
        for rid, meta in metas.items():
            if rid in asked and meta.job() != asked[rid]:
                raise CollectionError(f"{path}: rollout {rid} was simulated for another job ({meta.job()} != "
                                      f"{asked[rid]}); use another directory")
    for path, problem in bad:                   # the directory is accepted: now change it
        aside = _aside(path)
        log(f"{stage}: {path.name}: {problem}; moved aside as {aside.name}, simulating it again")
        manifest["shards"].pop(path.name, None)
        corrupt.append(path.name)
    for k, path, metas in checks:
        asked_ids = {job.rollout_id for job in groups.get(k, ())}
        if not asked_ids:
            continue
        if set(metas) == asked_ids:
            kept.add(k)
            continue
        log(f"{stage}: {path.name}: holds rollouts {min(metas)}..{max(metas)} ({len(metas)}), now asked for "
            f"{min(asked_ids)}..{max(asked_ids)} ({len(asked_ids)}); simulating it again whole")
        manifest["shards"].pop(path.name, None)
        path.unlink()
        resized.append(path.name)
    if corrupt or resized:
        _write_manifest(out_dir, manifest)
    return kept, corrupt, resized


def _aside(path: Path) -> Path:
    aside = path.with_name(path.name + ".corrupt")
    n = 1
    while aside.exists():
        aside = path.with_name(f"{path.name}.corrupt.{n}")
        n += 1
    path.rename(aside)
    return aside


def _remove_own_partials(out_dir: Path, log: Callable[[str], None], stage: str) -> None:
    for path in sorted(out_dir.iterdir()):
        match = OWN_PARTIAL_RE.match(path.name)
        if match is None or _alive(int(match.group(2))):
            continue
        log(f"{stage}: removing {path.name} (left unfinished by process {match.group(2)}, which is gone)")
        path.unlink()


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _index(out_dir: Path, groups: dict[int, tuple[RolloutJob, ...]]) -> pl.DataFrame:
    rows = []
    for k, group in groups.items():
        name = shard_name(k)
        metas = list_rollouts(out_dir / name)
        rows.extend(RolloutMeta.from_record(metas[job.rollout_id]).index_row(name) for job in group)
    return index_frame(rows)


def _summary(index: pl.DataFrame, kept: int, simulated: int, corrupt: int, resized: int,
             stats: RunStats) -> JobsSummary:
    counts = dict(index.group_by("status").len().iter_rows())
    return JobsSummary(rollouts=index.height, ok=counts.get("ok", 0), fell=counts.get("fell", 0),
                       error=counts.get("error", 0), shards_kept=kept, shards_simulated=simulated,
                       shards_corrupt=corrupt, shards_resized=resized, retried=stats.retried)


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt in the block, so finished shards are kept and the lock released,
    unless someone handles SIGTERM already (a stage script: quad.stage's handlers, which
    also give exit status 143); only the main thread can install a handler."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL):
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _with_connect_timeout(spec: ExecutorSpec, params: Params) -> ExecutorSpec:
    """spec with collect.ray_connect_timeout_s where its maker left it unset (None)."""
    if spec.ray_connect_timeout_s is not None:
        return spec
    return dataclasses.replace(spec, ray_connect_timeout_s=params.collect.ray_connect_timeout_s)


def _hms(seconds: float) -> str:
    if seconds == float("inf") or seconds != seconds:
        return "?"
    s = round(seconds)
    return f"{s // 3600}h{s % 3600 // 60:02d}m{s % 60:02d}s"
