"""Stage `dataset` (§IV-B): one row per rollout, read back from the MCAP logs.

Inputs of the network (eq. 15): the 12 Q weights (``q_roll`` ... ``q_vz``) and the 12-element
desired body state (``d_roll`` ... ``d_vz``) of eq. 6. The desired state of a constant command
is level, at the desired yaw and height, at the start position (zero: every rollout starts at
the origin), moving at (vx, vy): so of the 12 desired columns only ``d_vx`` and ``d_vy`` vary;
they are kept as the paper lists them.

Targets: the 12 per-element error norms (``e_roll`` ... ``e_vz``, quad.metrics) over the
samples at the MPC step, and ``e_composite``. A rollout that fell stopped early; its norms are
computed as if its last logged state and reference were held until the end of the planned
window (every missing MPC step repeats the last error), so that a Q that falls looks as bad as
it is rather than better for being short. Rollouts with status ``error`` have no steps and no
targets: they stay in the index, not here.

The split (train / val / test) is by rollout, from a permutation seeded by dataset.seed.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import polars as pl

from quad.config import STATE_NAMES, Params
from quad.metrics import composite_norm, error_norms
from quad.parallel import ExecutorSpec, run_tasks
from quad.pipeline.rollout_jobs import Q_COLUMNS, rollout_fingerprint
from quad.pipeline.shards import INDEX_NAME
from quad.recording.mcap_log import read_shard

DESIRED_COLUMNS = tuple(f"d_{name}" for name in STATE_NAMES)
NORM_COLUMNS = (*(f"e_{name}" for name in STATE_NAMES), "e_composite")
INPUT_COLUMNS = (*Q_COLUMNS, *DESIRED_COLUMNS)


def desired_state(params: Params, vx: float, vy: float) -> np.ndarray:
    """The desired body state (12,) of eq. 6 for a constant command (vx, vy), at the start."""
    x = np.zeros(12)
    x[STATE_NAMES.index("pz")] = params.mpc.desired_height_m
    x[STATE_NAMES.index("vx")] = vx
    x[STATE_NAMES.index("vy")] = vy
    return x


def held_norms(state: np.ndarray, reference: np.ndarray, planned_steps: int) -> np.ndarray:
    """Error norms (12,) over planned_steps samples; state, reference (K, 12) with K <= planned_steps,
    the last sample held for the missing ones (a rollout that fell)."""
    k = state.shape[0]
    if k == 0:
        raise ValueError("no samples")
    if k > planned_steps:
        raise ValueError(f"{k} samples for a window of {planned_steps} MPC steps")
    norms_sq = error_norms(state, reference) ** 2
    last = reference[-1] - state[-1]
    return np.sqrt(norms_sq + (planned_steps - k) * last**2)


@dataclasses.dataclass(frozen=True)
class ShardJob:
    """One shard to read: its rows of the index (rollouts with steps), as dicts."""

    path: Path
    params: Params
    fingerprint: str
    rows: tuple[dict, ...]


def shard_rows(job: ShardJob) -> list[dict]:
    """Dataset rows of one shard's rollouts with steps (worker function). Q, the command and
    the planned window come from the index; the steps from the shard, whose metadata must
    carry the current fingerprint."""
    params = job.params
    metas, arrays = read_shard(job.path, fields=("time_s", "state", "reference"))
    per_mpc = params.ticks_per_mpc // params.recording.collection_every_ticks
    out = []
    for index_row in job.rows:
        rid = index_row["rollout_id"]
        meta = metas.get(rid, {})
        if meta.get("fingerprint") != job.fingerprint:
            raise ValueError(f"{job.path}: rollout {rid} was simulated under other parameters or code (fingerprint "
                             f"{meta.get('fingerprint')} != {job.fingerprint}); rerun the collect stage")
        if rid not in arrays:
            raise ValueError(f"{job.path}: rollout {rid} is in the index but has no steps in its shard")
        a = arrays[rid]
        state, reference = a["state"][::per_mpc], a["reference"][::per_mpc]
        planned = round(float(index_row["planned_duration_s"]) / params.mpc.step_s)
        norms = held_norms(state, reference, planned)
        row = {"rollout_id": rid, "status": index_row["status"], "fell": bool(index_row["fell"]),
               "samples": state.shape[0], **{c: float(index_row[c]) for c in Q_COLUMNS}}
        row.update(dict(zip(DESIRED_COLUMNS, desired_state(params, index_row["vx"], index_row["vy"]).tolist(),
                            strict=True)))
        row.update(dict(zip(NORM_COLUMNS[:12], norms.tolist(), strict=True)))
        row["e_composite"] = composite_norm(norms)
        out.append(row)
    return out


def split_labels(rollout_ids: np.ndarray, *, seed: int, val_fraction: float, test_fraction: float) -> list[str]:
    """'train' / 'val' / 'test' for each id, from a permutation seeded by seed (order-independent)."""
    order = np.argsort(rollout_ids, kind="stable")
    n = len(rollout_ids)
    perm = np.random.default_rng(seed).permutation(n)
    n_test, n_val = round(n * test_fraction), round(n * val_fraction)
    labels = np.full(n, "train", dtype=object)
    labels[perm[:n_test]] = "test"
    labels[perm[n_test : n_test + n_val]] = "val"
    out = np.empty(n, dtype=object)
    out[order] = labels
    return out.tolist()


def build_dataset(params: Params, rollouts_dir: str | Path, *, workers: int = 0) -> pl.DataFrame:
    """The dataset frame of a finished collection (its index and shards)."""
    rollouts_dir = Path(rollouts_dir)
    index_path = rollouts_dir / INDEX_NAME
    if not index_path.exists():
        raise FileNotFoundError(f"{index_path}: no rollout index (run the collect stage first)")
    index = pl.read_parquet(index_path)
    fp = rollout_fingerprint(params)
    every = params.recording.collection_every_ticks
    for column, want in (("fingerprint", fp), ("every_ticks", every)):
        if column not in index.columns:
            raise ValueError(f"{index_path}: no {column} column (written by older code); rerun the collect stage")
        other = index.filter(pl.col(column) != want)
        if other.height:
            raise ValueError(f"{index_path}: {other.height} of {index.height} rollouts have {column} "
                             f"{other[column][0]}, the current params and code give {want}; rerun the collect stage")
    stepped = index.filter(pl.col("status") != "error").sort("rollout_id")
    if stepped.height == 0:
        raise ValueError(f"{rollouts_dir}: no rollout with steps to learn from")
    jobs = [ShardJob(rollouts_dir / name, params, fp, tuple(group.to_dicts()))
            for (name,), group in sorted(stepped.group_by("shard"), key=lambda g: g[0])]
    results: dict[int, list[dict]] = {}
    run_tasks(
        shard_rows, jobs, ExecutorSpec(kind="local", workers=workers), lambda i, rows: results.__setitem__(i, rows)
    )
    frame = pl.DataFrame([row for i in range(len(jobs)) for row in results[i]]).sort("rollout_id")
    d = params.dataset
    split = split_labels(
        frame["rollout_id"].to_numpy(), seed=d.seed, val_fraction=d.val_fraction, test_fraction=d.test_fraction
    )
    frame = frame.with_columns(pl.Series("split", split, dtype=pl.String))
    columns = ["rollout_id", "split", "status", "fell", "samples", *INPUT_COLUMNS, *NORM_COLUMNS]
    return frame.select(columns)
