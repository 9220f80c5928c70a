"""What one rollout job is, what is recorded about it, and the worker that simulates a shard of them.

- :class:`RolloutJob`: everything that, with the params, decides a rollout: its id, the Q
  diagonal (12,) in eq. 6 order, the command (vx, vy) in m/s, the simulator seed, the duration,
  and (robust rollouts only) its disturbance draw (quad.sim.disturbance_draw), which replaces
  params.sim.disturbance for that rollout. A job without one records no disturbance key at all,
  so a nominal shard and index are what they were before draws existed.
  Callers derive the seed from their own keys with :func:`derive_seed` (collect: (seed, id);
  a tuner: (seed, node, evaluation index)), so a rollout never depends on sharding or order.
- :class:`RolloutMeta`: the one record of a finished rollout: the job, the fingerprint of
  the params and robot files that simulated it, and the outcome. Its fields are the MCAP metadata
  keys of ``rollout/ID`` (:meth:`RolloutMeta.to_record`) and, with Q spread into
  ``q_roll`` ... ``q_vz``, the columns of the index (:data:`INDEX_SCHEMA`): spelled once, here.
- :func:`rollout_fingerprint`: the hash of every parameter that changes what a rollout of a
  given job is (robot, sim, controller, gait, MPC but its Q sets, the logging) and of the
  robot's files; :func:`work_fingerprint` adds the source files that simulate and log it
  (quad.sources.ROLLOUT_SOURCES): the key of folders that keep shards between runs.
- :func:`simulate_shard`: the worker function (quad.parallel): simulates a shard's jobs into an
  MCAP file in a private temporary folder and returns its bytes (no shared filesystem needed),
  with its wall time and host (measurements: they go to the caller's timing table, never into
  the shard or the index, so that the same jobs give the same bytes).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import socket
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import polars as pl

from quad.columns import Q_COLUMNS
from quad.config import Params
from quad.recording.mcap_log import ShardWriter, from_result
from quad.recording.robot_meta import robot_record
from quad.robot.mjcf import load_robot
from quad.sim.disturbance_draw import DRAW_COLUMNS, DisturbanceDraw
from quad.sim.rollout import rollout
from quad.sources import PACKAGE, ROLLOUT_SOURCES, source_digest


@dataclasses.dataclass(frozen=True)
class RolloutJob:
    """One rollout to simulate. q: Q diagonal (12,) in eq. 6 order; vx, vy in m/s (body frame)."""

    rollout_id: int
    q: tuple[float, ...]
    vx: float
    vy: float
    sim_seed: int
    duration_s: float
    disturbance: DisturbanceDraw | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", tuple(float(v) for v in self.q))
        if isinstance(self.disturbance, dict):                  # read back from a metadata record
            object.__setattr__(self, "disturbance", DisturbanceDraw.from_record(self.disturbance))
        if len(self.q) != 12 or not all(np.isfinite(self.q)):
            raise ValueError(f"rollout {self.rollout_id}: q must be 12 finite weights, got {self.q}")
        if self.rollout_id < 0:
            raise ValueError(f"rollout id {self.rollout_id}: ids are non-negative")

    def base_fields(self) -> dict:
        """The job's fields by name, the draw kept as a DisturbanceDraw (not asdict's plain dict)."""
        return {name: getattr(self, name) for name in JOB_FIELDS}


JOB_FIELDS = tuple(f.name for f in dataclasses.fields(RolloutJob))


@dataclasses.dataclass(frozen=True)
class RolloutMeta(RolloutJob):
    """A finished rollout: its job, the fingerprint it was simulated under, and the outcome.
    status: ``ok``, ``fell`` or ``error`` (no steps; the message in ``error``)."""

    fingerprint: str = ""
    status: str = "error"
    fell: bool = False
    fall_time_s: float | None = None
    planned_duration_s: float | None = None
    mpc_failures: int = 0
    error: str | None = None
    stance: str = ""
    every_ticks: int = 0

    def job(self) -> RolloutJob:
        return RolloutJob(**self.base_fields())

    def to_record(self) -> dict:
        """The MCAP metadata (JSON values by field name; the writer adds ``id``); no ``disturbance``
        key for a nominal rollout."""
        record = {**dataclasses.asdict(self), "q": list(self.q)}
        if self.disturbance is None:
            del record["disturbance"]
        else:
            record["disturbance"]["payload_offset_B_m"] = list(self.disturbance.payload_offset_B_m)
        return record

    @classmethod
    def from_record(cls, record: dict) -> RolloutMeta:
        names = {f.name for f in dataclasses.fields(cls)}
        missing = names - set(record) - {"disturbance"}
        if missing:
            raise KeyError(f"metadata without {sorted(missing)} (written by older code?)")
        return cls(**{k: v for k, v in record.items() if k in names})

    def index_row(self, shard: str) -> dict:
        """The index row: INDEX_SCHEMA's columns, and DRAW_COLUMNS' for a disturbed rollout."""
        row = {"rollout_id": self.rollout_id, "shard": shard, **dict(zip(Q_COLUMNS, self.q, strict=True))}
        row.update({f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                    if f.name not in ("rollout_id", "q", "disturbance")})
        if self.disturbance is not None:
            row.update(self.disturbance.columns())
        return row


_POLARS = {"int": pl.Int64, "float": pl.Float64, "str": pl.String, "bool": pl.Boolean,
           "float | None": pl.Float64, "str | None": pl.String}
INDEX_SCHEMA = {"rollout_id": pl.Int64, "shard": pl.String, **{c: pl.Float64 for c in Q_COLUMNS},
                **{f.name: _POLARS[f.type] for f in dataclasses.fields(RolloutMeta)
                   if f.name not in ("rollout_id", "q", "disturbance")}}
DRAW_SCHEMA = {c: pl.Float64 for c in DRAW_COLUMNS}
"""The index's columns of a disturbed collection, after INDEX_SCHEMA's."""


def index_schema(rows: list[dict]) -> dict:
    """INDEX_SCHEMA, with DRAW_SCHEMA when the rows carry disturbance draws (all or none may)."""
    drawn = {DRAW_COLUMNS[0] in row for row in rows}
    if len(drawn) > 1:
        raise ValueError("an index of disturbed and nominal rollouts together: one collection is one or the other")
    return {**INDEX_SCHEMA, **DRAW_SCHEMA} if drawn == {True} else INDEX_SCHEMA


def index_frame(rows: list[dict]) -> pl.DataFrame:
    """The index (one row per rollout, sorted by id) from RolloutMeta.index_row rows."""
    return pl.DataFrame(rows, schema=index_schema(rows)).sort("rollout_id")


def code_fingerprint(package: Path = PACKAGE) -> str:
    """Hash of the ROLLOUT_SOURCES: shards simulated by other code are not taken for this code's."""
    return source_digest(ROLLOUT_SOURCES, package=package, suffixes=(".py", ".xml"))


def rollout_fingerprint(params: Params) -> str:
    """Hash (16 hex) of what a rollout of a given job is: every parameter that changes it and the
    robot's files (their digest, quad.robot.files: the MJCF, its includes and assets). Recorded in
    every shard and index row. The sensor sections (estimation, sensors, latency) count only when
    estimation.mode is not truth.

    Not the code: a change of code that leaves a rollout's bytes alone leaves a collection's bytes
    alone, so a lock committed after such a change (``dvc commit``) is what a fresh clone's ``dvc
    repro`` gives. Which code simulated a collection is DVC's dependency of the collecting stages and
    part of :func:`work_fingerprint`, the key of every work folder that keeps shards across runs."""
    parts = {name: dataclasses.asdict(getattr(params, name))
             for name in ("robot", "sim", "control", "gait", "swing", "stance")}
    parts["robot"].pop("files_dir", None)       # where DVC looks for the files, not what they are
    parts["mpc"] = {k: v for k, v in dataclasses.asdict(params.mpc).items() if k != "q_sets"}
    parts["recording"] = {"every_ticks": params.recording.collection_every_ticks,
                          "foxglove": params.recording.foxglove_in_collections}
    parts["robot_files"] = load_robot(params.robot.model, params.robot.names).digest
    if params.estimation.mode != "truth":       # under truth the sensor sections change nothing
        parts.update({name: dataclasses.asdict(getattr(params, name)) for name in ("estimation", "sensors", "latency")})
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def work_fingerprint(params: Params) -> str:
    """Hash (16 hex) of :func:`rollout_fingerprint` and :func:`code_fingerprint`: the key of folders
    that keep simulated shards between runs (collect's work folder, the tuners' evaluations), so that
    shards simulated by other code are never reused by this code."""
    return hashlib.sha256(f"{rollout_fingerprint(params)}|{code_fingerprint()}".encode()).hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class ShardTask:
    """One shard to simulate. rollout_fn is quad.sim.rollout.rollout (tests inject failures)."""

    name: str
    jobs: tuple[RolloutJob, ...]
    params: Params
    fingerprint: str
    rollout_fn: Callable = rollout


@dataclasses.dataclass(frozen=True)
class ShardOutput:
    name: str
    mcap: bytes
    statuses: tuple[str, ...]
    wall_s: float
    host: str          # hostname, or hostname/ray-node-id


def simulate_shard(task: ShardTask) -> ShardOutput:
    """Simulate every job of a shard (in id order); the finished MCAP file as bytes."""
    params = task.params
    every = params.recording.collection_every_ticks
    statuses = []
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="quad-shard-") as tmp:
        path = Path(tmp) / task.name
        with ShardWriter(path, foxglove=params.recording.foxglove_in_collections) as writer:
            for job in task.jobs:
                base = dict(job.base_fields(), fingerprint=task.fingerprint, stance=params.control.stance,
                            every_ticks=every)
                run_params = params if job.disturbance is None else job.disturbance.applied(params)
                try:
                    result = task.rollout_fn(params=run_params, q_diag=np.array(job.q), command_xy=(job.vx, job.vy),
                                             duration_s=job.duration_s, seed=job.sim_seed)
                    problem = _non_finite(result)
                except Exception as exc:  # a diverging or failing rollout is data, not a crash of the run
                    result, problem = None, f"{type(exc).__name__}: {exc}"
                if problem is not None:
                    meta = RolloutMeta(**base, status="error", error=problem)
                    writer.add_failed(job.rollout_id, {**meta.to_record(), **robot_record(params.robot, always=False)})
                else:
                    meta = RolloutMeta(**base, status="fell" if result.fell else "ok", fell=bool(result.fell),
                                       fall_time_s=result.fall_time_s, mpc_failures=int(result.mpc_failures),
                                       planned_duration_s=result.planned_duration_s)
                    record = {**meta.to_record(), **robot_record(params.robot, always=False)}
                    writer.add(job.rollout_id, from_result(result, every_ticks=every, meta=record, timings=False))
                statuses.append(meta.status)
        return ShardOutput(task.name, path.read_bytes(), tuple(statuses), time.perf_counter() - start, _where())


def _where() -> str:
    """The host, and in a Ray worker the node id (8 hex), of the process that ran a shard."""
    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        return f"{socket.gethostname()}/{ray.get_runtime_context().get_node_id()[:8]}"
    return socket.gethostname()


def _non_finite(result) -> str | None:
    for name in ("state", "reference", "tau_Nm", "forces_W"):
        bad = ~np.isfinite(getattr(result, name)).reshape(len(result.time_s), -1).all(axis=1)
        if bad.any():
            tick = int(np.argmax(bad))
            return f"non-finite {name} at t = {result.time_s[tick]:.4f} s"
    return None
