"""Stage `collect` (§IV-A): random Q and commands, simulated and logged as MCAP shards.

Rollout i draws its Q diagonal and command from a generator seeded by (collect.seed, i)
(quad.sampling), so what it gets does not depend on sharding, executor, worker count or
order. Shard k holds rollouts [k * shard_size, (k + 1) * shard_size) and is the unit of
work and of resume:

- a worker simulates a whole shard and returns the finished MCAP file as bytes (workers need
  no shared filesystem); the driver writes it as ``NAME.partial`` and renames it, so a file
  under a final name is always complete;
- a rerun keeps every finished shard whose metadata matches this configuration (the
  fingerprint of every parameter that changes a rollout and of the code that simulates and
  logs it) and simulates only the missing
  ones; leftover ``.partial`` files are unfinished and removed; a shard written under other
  parameters stops the run with a message naming it (nothing is overwritten);
- a rollout that raises or ends with a non-finite state is recorded with status ``error``
  and its message (MCAP metadata, no steps); its shard and the run go on.

When every shard is there, ``index.parquet`` is rebuilt from the shards' metadata: one row
per rollout, sorted by id, identical whatever the executor or order (but for ``wall_s``, the
measured simulation time).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import signal
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import polars as pl

from quad.config import STATE_NAMES, Params
from quad.parallel import ExecutorSpec, RunStats, local_workers, run_tasks
from quad.pipeline.io import write_bytes_atomic, write_parquet_atomic
from quad.recording.mcap_log import PARTIAL_SUFFIX, RecordingError, ShardWriter, from_result, list_rollouts
from quad.sampling import draw_q_and_command
from quad.sim.rollout import rollout
from quad.sources import source_digest

INDEX_NAME = "index.parquet"
SHARD_RE = re.compile(r"^shard-(\d{5,})\.mcap$")
Q_COLUMNS = tuple(f"q_{name}" for name in STATE_NAMES)
INDEX_SCHEMA = {"rollout_id": pl.Int64, "shard": pl.String, **{c: pl.Float64 for c in Q_COLUMNS},
                "vx": pl.Float64, "vy": pl.Float64, "seed": pl.Int64, "sim_seed": pl.Int64, "status": pl.String,
                "fell": pl.Boolean, "fall_time_s": pl.Float64, "planned_duration_s": pl.Float64,
                "mpc_failures": pl.Int64, "error": pl.String, "wall_s": pl.Float64}


def shard_name(index: int) -> str:
    return f"shard-{index:05d}.mcap"


def shard_ranges(rollouts: int, shard_size: int) -> list[range]:
    """Rollout ids of each shard, in shard order."""
    return [range(start, min(start + shard_size, rollouts)) for start in range(0, rollouts, shard_size)]


# The sources a shard's content depends on: the sampling, the robot, the controller, the simulation
# and the MCAP format (paths relative to the quad package; folders mean every file in them).
SHARD_SOURCES = ("config/fields.py", "config/controller.py", "config/load.py", "sampling.py", "robot", "control",
                 "sim", "recording/mcap_log.py", "recording/schema.py")


def code_fingerprint() -> str:
    """Hash of the SHARD_SOURCES: shards collected by other code are not taken for this code's."""
    return source_digest(SHARD_SOURCES, package=Path(__file__).resolve().parents[1], suffixes=(".py", ".xml"))


def fingerprint(params: Params) -> str:
    """Hash of every parameter that changes what a collected shard contains (not the executor,
    the worker count or the number of rollouts), and of the code that makes it."""
    c = params.collect
    parts = {name: dataclasses.asdict(getattr(params, name))
             for name in ("robot", "sim", "control", "gait", "swing", "stance")}
    parts["mpc"] = {k: v for k, v in dataclasses.asdict(params.mpc).items() if k != "q_sets"}
    parts["recording"] = {"every_ticks": params.recording.collection_every_ticks,
                          "foxglove": params.recording.foxglove_in_collections}
    parts["collect"] = {"duration_s": c.duration_s, "seed": c.seed, "q_range": c.q_range,
                        "vx_range_mps": c.vx_range_mps, "vy_range_mps": c.vy_range_mps, "shard_size": c.shard_size}
    parts["code"] = code_fingerprint()
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


def sim_seed(seed: int, rollout_id: int) -> int:
    """The simulator seed of a rollout (initial-state noise), derived from (seed, id)."""
    return int(np.random.SeedSequence([seed, rollout_id, 1]).generate_state(1)[0])


@dataclasses.dataclass(frozen=True)
class ShardTask:
    """One shard to simulate. rollout_fn is quad.sim.rollout.rollout (tests inject failures)."""

    index: int
    rollout_ids: range
    params: Params
    fingerprint: str
    rollout_fn: Callable = rollout


@dataclasses.dataclass(frozen=True)
class ShardOutput:
    index: int
    mcap: bytes
    statuses: tuple[str, ...]


def simulate_shard(task: ShardTask) -> ShardOutput:
    """Simulate every rollout of a shard; the finished MCAP file as bytes."""
    params, c = task.params, task.params.collect
    statuses = []
    with tempfile.TemporaryDirectory(prefix="quad-shard-") as tmp:
        path = Path(tmp) / shard_name(task.index)
        with ShardWriter(path, foxglove=params.recording.foxglove_in_collections) as writer:
            for rid in task.rollout_ids:
                q, command = draw_q_and_command(seed=c.seed, index=rid, q_range=c.q_range,
                                                vx_range=c.vx_range_mps, vy_range=c.vy_range_mps)
                meta = {"q": dict(zip(STATE_NAMES, q.tolist(), strict=True)), "command": list(command),
                        "seed": c.seed, "sim_seed": sim_seed(c.seed, rid), "fingerprint": task.fingerprint}
                start = time.perf_counter()
                try:
                    result = task.rollout_fn(params=params, q_diag=q, command_xy=command, duration_s=c.duration_s,
                                             seed=meta["sim_seed"])
                    problem = _non_finite(result)
                except Exception as exc:  # a diverging or failing rollout is data, not a crash of the run
                    result, problem = None, f"{type(exc).__name__}: {exc}"
                meta["wall_s"] = time.perf_counter() - start
                if problem is not None:
                    meta.update(status="error", fell=False, fall_time_s=None, error=problem, mpc_failures=0,
                                planned_duration_s=None, stance=params.control.stance)
                    writer.add_failed(rid, meta)
                else:
                    meta.update(status="fell" if result.fell else "ok", fell=bool(result.fell),
                                fall_time_s=result.fall_time_s, error=None, mpc_failures=int(result.mpc_failures),
                                planned_duration_s=result.planned_duration_s)
                    writer.add(rid, from_result(result, every_ticks=params.recording.collection_every_ticks,
                                                meta=meta))
                statuses.append(meta["status"])
        return ShardOutput(task.index, path.read_bytes(), tuple(statuses))


def _non_finite(result) -> str | None:
    for name in ("state", "reference", "tau_Nm", "forces_W"):
        bad = ~np.isfinite(getattr(result, name)).reshape(len(result.time_s), -1).all(axis=1)
        if bad.any():
            tick = int(np.argmax(bad))
            return f"non-finite {name} at t = {result.time_s[tick]:.4f} s"
    return None


@dataclasses.dataclass(frozen=True)
class CollectSummary:
    rollouts: int
    ok: int
    fell: int
    error: int
    shards_kept: int
    shards_simulated: int
    retried: int
    wall_s: float


class CollectionError(RuntimeError):
    """The output folder holds something this configuration cannot reuse (named in the message)."""


def _existing_shards(out_dir: Path, ranges: list[range], fp: str, log: Callable[[str], None]) -> set[int]:
    """Indices of finished shards that belong to this configuration; removes unfinished files."""
    for partial in sorted(out_dir.glob(f"*{PARTIAL_SUFFIX}")):
        log(f"collect: removing {partial.name} (an unfinished shard of an interrupted run)")
        partial.unlink()
    done = set()
    for path in sorted(out_dir.glob("*.mcap")):
        match = SHARD_RE.match(path.name)
        if match is None:
            raise CollectionError(f"{path}: not a shard name of this collection (shard-NNNNN.mcap); move it away")
        k = int(match.group(1))
        if k >= len(ranges):
            raise CollectionError(f"{path}: beyond the {len(ranges)} shards of collect.rollouts = {ranges[-1].stop}; "
                                  f"remove {out_dir} to collect afresh")
        try:
            metas = list_rollouts(path)
        except RecordingError as exc:
            raise CollectionError(f"{exc}; remove the file and rerun to simulate it again") from None
        fps = {m.get("fingerprint") for m in metas.values()}
        if fps != {fp}:
            raise CollectionError(f"{path}: collected under other parameters or code (fingerprint "
                                  f"{sorted(map(str, fps))} != {fp}); remove {out_dir} (or restore the params and "
                                  f"code) and rerun")
        if sorted(metas) != list(ranges[k]):
            raise CollectionError(f"{path}: holds rollouts {min(metas)}..{max(metas)} ({len(metas)}), expected "
                                  f"{ranges[k].start}..{ranges[k].stop - 1}; remove it and rerun")
        done.add(k)
    return done


def index_rows(out_dir: Path, ranges: list[range]) -> pl.DataFrame:
    """The rollout index from the shards' metadata: one row per rollout, sorted by id."""
    rows: dict[str, list] = {name: [] for name in INDEX_SCHEMA}
    for k in range(len(ranges)):
        name = shard_name(k)
        metas = list_rollouts(out_dir / name)
        for rid in sorted(metas):
            m = metas[rid]
            rows["rollout_id"].append(rid)
            rows["shard"].append(name)
            for col, state_name in zip(Q_COLUMNS, STATE_NAMES, strict=True):
                rows[col].append(float(m["q"][state_name]))
            rows["vx"].append(float(m["command"][0]))
            rows["vy"].append(float(m["command"][1]))
            for key in ("seed", "sim_seed", "status", "fell", "fall_time_s", "planned_duration_s", "mpc_failures",
                        "error", "wall_s"):
                rows[key].append(m[key])
    return pl.DataFrame(rows, schema=INDEX_SCHEMA)


def collect(params: Params, out_dir: str | Path, *, rollout_fn: Callable = rollout,
            log: Callable[[str], None] | None = None) -> CollectSummary:
    """Simulate the missing shards of ``params.collect`` into out_dir and rebuild its index.

    Interrupting it (SIGINT, SIGTERM) keeps every finished shard; rerunning finishes the rest.
    """
    log = log or (lambda line: print(line, file=sys.stderr, flush=True))
    c = params.collect
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ranges = shard_ranges(c.rollouts, c.shard_size)
    fp = fingerprint(params)
    kept = _existing_shards(out_dir, ranges, fp, log)
    todo = [k for k in range(len(ranges)) if k not in kept]
    tasks = [ShardTask(k, ranges[k], params, fp, rollout_fn) for k in todo]
    n_todo = sum(len(ranges[k]) for k in todo)
    workers = local_workers(c.workers) if c.executor == "local" else c.workers
    log(f"collect: {c.rollouts} rollouts in {len(ranges)} shards of {c.shard_size}; {len(kept)} shards kept, "
        f"{len(todo)} to simulate ({n_todo} rollouts) on {c.executor} ({workers or 'all'} workers)")
    start = time.perf_counter()
    progress = {"rollouts": 0, "shards": 0}

    def on_done(i: int, out: ShardOutput) -> None:
        write_bytes_atomic(out_dir / shard_name(out.index), out.mcap)
        progress["rollouts"] += len(out.statuses)
        progress["shards"] += 1
        elapsed = time.perf_counter() - start
        rate = progress["rollouts"] / elapsed
        eta = (n_todo - progress["rollouts"]) / rate if rate > 0 else float("inf")
        log(f"collect: {shard_name(out.index)} ({out.statuses.count('fell')} fell, {out.statuses.count('error')} "
            f"error) | {progress['shards']}/{len(todo)} shards, {progress['rollouts']}/{n_todo} rollouts, "
            f"{rate:.1f} rollouts/s, ETA {_hms(eta)}")

    spec = ExecutorSpec(kind=c.executor, workers=c.workers, ray_address=c.ray_address,
                        max_in_flight_per_worker=c.max_in_flight_per_worker, max_retries=c.max_retries)
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        stats = run_tasks(simulate_shard, tasks, spec, on_done)
    except KeyboardInterrupt:
        finished = len(kept) + progress["shards"]
        log(f"collect: interrupted; {finished}/{len(ranges)} finished shards are kept in {out_dir}. "
            "Rerun the same command (`dvc repro collect`) to simulate only the missing ones.")
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
    frame = index_rows(out_dir, ranges)
    write_parquet_atomic(frame, out_dir / INDEX_NAME)
    summary = _summary(frame, len(kept), len(todo), stats, time.perf_counter() - start)
    log(f"collect: done: {summary.rollouts} rollouts, {summary.ok} ok, {summary.fell} fell, {summary.error} error, "
        f"{summary.retried} shards retried, {summary.wall_s:.0f} s")
    return summary


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _summary(frame: pl.DataFrame, kept: int, simulated: int, stats: RunStats, wall_s: float) -> CollectSummary:
    counts = dict(frame.group_by("status").len().iter_rows())
    return CollectSummary(rollouts=frame.height, ok=counts.get("ok", 0), fell=counts.get("fell", 0),
                          error=counts.get("error", 0), shards_kept=kept, shards_simulated=simulated,
                          retried=stats.retried, wall_s=wall_s)


def _hms(seconds: float) -> str:
    if not np.isfinite(seconds):
        return "?"
    s = round(seconds)
    return f"{s // 3600}h{s % 3600 // 60:02d}m{s % 60:02d}s"
