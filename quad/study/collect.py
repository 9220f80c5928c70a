"""Stage `collect` (§IV-A): random Q and commands, simulated and logged as MCAP shards.

``collect`` is "sample ``collect.rollouts`` jobs + :func:`quad.store.shards.simulate_jobs`":
rollout i draws its Q diagonal and command from a generator seeded by (collect.seed, i)
(quad.sampling) and its simulator seed from (collect.seed, i) (:func:`sim_seed`), so what it
gets does not depend on sharding, executor, worker count or order. Sharding, resume, verified
kept shards, the lock and the index are simulate_jobs' (see its module docstring).

Two ways to run it:

- ``collect(params, out_dir)``: simulate straight into out_dir (resumable there);
- ``collect(params, out_dir, work_root=W)`` (the DVC stage): simulate into the untracked work
  folder ``W/<key>`` (:func:`work_key`: the fingerprint of params, robot files and code, and the
  sampling: seed, ranges, duration, shard size; *not* the number of rollouts), then assemble
  out_dir from it with hard links (copies across filesystems). out_dir is then an ordinary DVC
  output (no ``persist``): DVC caches it, ``dvc checkout`` / ``dvc exp apply`` restore it, and
  DVC may delete it before a run without losing anything, because the simulated shards live
  on in the work folder. Switching configurations back and forth (``dvc exp run -S ...``)
  never deletes simulated data; an interrupted run resumes from the work folder; growing
  ``collect.rollouts`` reuses every finished shard. Delete ``W/<key>`` folders by hand to
  reclaim disk.

Either way, out_dir proves itself: its last file, written atomically after the shards and the
index, is ``manifest.json`` (:data:`OUTPUT_MANIFEST_NAME`), the size and sha256 of every shard
(``shard-NNNNN.mcap``) and of ``index.parquet`` in it, with a format tag::

    {"files": {"index.parquet": {"sha256": "...", "size": 1234}, "shard-00000.mcap": {...}, ...},
     "format": "quad-rollouts/1"}

It holds nothing but these (no times, no hosts), so the same collection gives the same bytes. The
dataset stage verifies it, and the index against each shard's own metadata, before reading
anything (quad.study.dataset). With a work folder, out_dir is checked before anything is
simulated: a folder holding anything but collect's own files (a foreign ``*.partial``, notes) is
refused at once, with nothing changed.

Measurements (wall times, hosts, what was kept or simulated this time) go to the run report
(:class:`CollectRun`), never into the shards or the index.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from quad.columns import Q_COLUMNS
from quad.config import Params
from quad.config.commands import check_stage_commands
from quad.parallel import ExecutorSpec
from quad.sampling import derive_seed, draw_q_and_command
from quad.sim.disturbance_draw import draw_disturbance
from quad.sim.rollout import rollout
from quad.sources import source_digest
from quad.store.io import DATA_MAX_BYTES, open_input_file, special_kind, write_text_atomic
from quad.store.lock import DirectoryLock
from quad.store.rollout_jobs import INDEX_SCHEMA, RolloutJob, rollout_fingerprint, work_fingerprint
from quad.store.shards import (
    INDEX_NAME,
    MANIFEST_NAME,
    OUTPUT_MANIFEST_FORMAT,
    OUTPUT_MANIFEST_NAME,
    SHARD_RE,
    CollectionError,
    shard_name,
    simulate_jobs,
)

if TYPE_CHECKING:
    from quad.config.robust import DisturbanceDistributionConfig

__all__ = [
    "INDEX_NAME",
    "INDEX_SCHEMA",
    "OUTPUT_MANIFEST_FORMAT",
    "OUTPUT_MANIFEST_NAME",
    "Q_COLUMNS",
    "CollectRun",
    "CollectSummary",
    "CollectionError",
    "collect",
    "collect_jobs",
    "file_digest",
    "shard_name",
    "sim_seed",
    "work_key",
]


OUTPUT_FILES = (INDEX_NAME, MANIFEST_NAME, OUTPUT_MANIFEST_NAME)
"""The names, besides the shards, that collect may find in (and replace with) its output folder."""


def sim_seed(seed: int, rollout_id: int) -> int:
    """The simulator seed of a collected rollout (initial-state noise), derived from (seed, id)."""
    return derive_seed(seed, rollout_id, 1)


def collect_jobs(params: Params, disturbances: DisturbanceDistributionConfig | None = None) -> list[RolloutJob]:
    """The collection's jobs: rollout i's Q and command drawn from (collect.seed, i), and with
    ``disturbances`` its disturbance too (quad.sim.disturbance_draw, from the same keys)."""
    c = params.collect
    jobs = []
    for rid in range(c.rollouts):
        q, (vx, vy) = draw_q_and_command(seed=c.seed, index=rid, q_range=c.q_range, vx_range=c.vx_range_mps,
                                         vy_range=c.vy_range_mps)
        draw = None if disturbances is None else draw_disturbance(disturbances, seed=c.seed, rollout_id=rid)
        jobs.append(RolloutJob(rid, tuple(q.tolist()), vx, vy, sim_seed(c.seed, rid), c.duration_s, draw))
    return jobs


def work_key(params: Params, disturbances: DisturbanceDistributionConfig | None = None) -> str:
    """Name of the collection's work folder: what its shards are, not how many there are."""
    c = params.collect
    parts = {"rollout": work_fingerprint(params), "sampling": source_digest(("sampling.py",)), "seed": c.seed,
             "q_range": c.q_range, "vx_range_mps": c.vx_range_mps, "vy_range_mps": c.vy_range_mps,
             "duration_s": c.duration_s, "shard_size": c.shard_size}
    if disturbances is not None:             # a nominal collection's key stays what it was
        parts["disturbances"] = dataclasses.asdict(disturbances)
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class CollectSummary:
    """What the collection holds (deterministic: the same for the same params and code)."""

    rollouts: int
    ok: int
    fell: int
    error: int
    fingerprint: str


@dataclasses.dataclass(frozen=True)
class CollectRun:
    """What this run did and how long it took (measurements; not part of any hashed output)."""

    shards_kept: int
    shards_simulated: int
    shards_corrupt: int
    shards_resized: int
    retried: int
    wall_s: float
    work_dir: str
    hosts: dict


def collect(params: Params, out_dir: str | Path, *, work_root: str | Path | None = None,
            rollout_fn: Callable = rollout, log: Callable[[str], None] | None = None,
            disturbances: DisturbanceDistributionConfig | None = None) -> tuple[CollectSummary, CollectRun]:
    """Simulate the missing shards of ``params.collect`` and write out_dir (module docstring);
    with ``disturbances``, every rollout under its own draw from them (stage robust_collect).

    Interrupting it (SIGINT, SIGTERM) keeps every finished shard; rerunning finishes the rest.
    """
    log = log or (lambda line: print(line, file=sys.stderr, flush=True))
    c = params.collect
    check_stage_commands(params, "collect.")
    out_dir = Path(out_dir)
    work_dir = out_dir if work_root is None else Path(work_root) / work_key(params, disturbances)
    spec = ExecutorSpec(kind=c.executor, workers=c.workers, ray_address=c.ray_address,
                        max_in_flight_per_worker=c.max_in_flight_per_worker, max_retries=c.max_retries)
    start = time.perf_counter()
    jobs = collect_jobs(params, disturbances)
    if work_dir == out_dir:
        result = simulate_jobs(params, jobs, out_dir, spec=spec, shard_size=c.shard_size, rollout_fn=rollout_fn,
                               log=log)
        with DirectoryLock(out_dir, stage="collect", log=log):
            write_output_manifest(out_dir)
    else:
        with DirectoryLock(out_dir, stage="collect", log=log):     # out_dir's owner for the whole run
            check_output_folder(out_dir)                            # before simulating anything
            result = simulate_jobs(params, jobs, work_dir, spec=spec, shard_size=c.shard_size,
                                   rollout_fn=rollout_fn, log=log)
            _assemble(work_dir, out_dir, sorted(set(result.index["shard"].to_list())))
    s = result.summary
    hosts: dict[str, dict] = {}
    for t in result.timing:
        h = hosts.setdefault(t["host"], {"shards": 0, "rollouts": 0, "wall_s": 0.0})
        h["shards"] += 1
        h["rollouts"] += t["rollouts"]
        h["wall_s"] += t["wall_s"]
    run = CollectRun(shards_kept=s.shards_kept, shards_simulated=s.shards_simulated, shards_corrupt=s.shards_corrupt,
                     shards_resized=s.shards_resized, retried=s.retried, wall_s=time.perf_counter() - start,
                     work_dir=str(work_dir), hosts=hosts)
    summary = CollectSummary(rollouts=s.rollouts, ok=s.ok, fell=s.fell, error=s.error,
                             fingerprint=rollout_fingerprint(params))
    log(f"collect: done: {s.rollouts} rollouts, {s.ok} ok, {s.fell} fell, {s.error} error; shards: "
        f"{s.shards_kept} kept, {s.shards_simulated} simulated ({s.shards_corrupt} corrupt, {s.shards_resized} "
        f"resized, {s.retried} retried), {run.wall_s:.0f} s")
    return summary, run


def file_digest(path: Path) -> dict:
    """``{"sha256": hex digest, "size": bytes}`` of a file collect wrote, read once in blocks (a FIFO
    or device put in its place is refused: InputFileError)."""
    with open_input_file(path, what="file of a rollouts folder", max_bytes=DATA_MAX_BYTES) as f:
        digest = hashlib.file_digest(f, "sha256").hexdigest()
        return {"sha256": digest, "size": os.fstat(f.fileno()).st_size}


def output_manifest_text(folder: Path) -> str:
    """The manifest of a collect output folder as it is now: every shard in it and the index."""
    shards = sorted(path.name for path in folder.iterdir() if SHARD_RE.match(path.name))
    files = {name: file_digest(folder / name) for name in [*shards, INDEX_NAME]}
    return json.dumps({"format": OUTPUT_MANIFEST_FORMAT, "files": files}, indent=1, sort_keys=True) + "\n"


def write_output_manifest(folder: Path) -> None:
    """Write the folder's manifest (atomically): the last file of a collection, after shards and index."""
    write_text_atomic(folder / OUTPUT_MANIFEST_NAME, output_manifest_text(folder))


def check_output_folder(out_dir: Path) -> None:
    """Refuse an output folder that holds anything but collect's own files (CollectionError, one line).

    _assemble replaces out_dir whole, so anything else in it would be lost: the run stops instead,
    before it simulates anything, and again (the same check) just before it replaces the folder."""
    if not os.path.lexists(out_dir):
        return
    if out_dir.is_symlink() or not out_dir.is_dir():
        kind = special_kind(out_dir) or ("a dangling symlink" if out_dir.is_symlink() else "a regular file")
        raise CollectionError(f"{out_dir}: {kind}, not a folder; collect writes a folder of shards there "
                              "(nothing was changed)")
    for path in sorted(out_dir.iterdir()):
        if not (SHARD_RE.match(path.name) or path.name in OUTPUT_FILES):
            raise CollectionError(f"{path}: not an output of collect; move it away (nothing was changed)")


def _assemble(work_dir: Path, out_dir: Path, shards: list[str]) -> None:
    """out_dir := the given shards of work_dir, its index (hard links; copies across devices) and
    the manifest of both, written last. The caller holds out_dir's lock."""
    check_output_folder(out_dir)
    tmp = out_dir.with_name(f"{out_dir.name}.{os.getpid()}.partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name in [*shards, INDEX_NAME]:
        try:
            os.link(work_dir / name, tmp / name)
        except OSError:
            shutil.copy2(work_dir / name, tmp / name)
    write_output_manifest(tmp)
    if out_dir.exists():
        shutil.rmtree(out_dir)
    tmp.rename(out_dir)
