"""Stage `refine`: model-based refinement of the surrogate, so the schedule improves where it matters.

The paper's method is one shot: collect, fit, optimise. ``refine`` turns it into a model-based
optimisation loop of ``refine.rounds`` rounds; in round r:

1. **propose** (quad.methods.refine_propose): at every grid node, ``refine.per_node`` ln Q that
   minimise the ensemble's lower confidence bound of the composite, descended from the current
   schedule's Q, the node's best seen Q and random starts, inside a box trust region around each
   start, kept apart by a greedy diverse selection;
2. **evaluate**: simulate them at the node's exact command (:class:`Evaluator`; the stage's is
   quad.methods.refine_rollouts.RolloutEvaluator: the collection's executors and MCAP logging);
3. **grow the data**: the new rows join the training rows; a node's best seen (the grid table's
   ``best_*``, the targets of ``match_best``) becomes the new rollout when it stands and is lower;
4. **retrain** the ensemble (:class:`Trainer`, warm start from the round before);
5. **re-optimise** the schedule (:class:`Reoptimiser`: the optimise stage's code through the
   ensemble mean, objective ``refine.objective``).

Evaluator, trainer and re-optimiser are injected, so the same loop runs on rollouts (the stage) and
on a synthetic function (tests). Randomness: the random starts of round r come from a generator
seeded by (refine.seed, r); the rest is deterministic given the data.

Resume: each finished step of a round is a file in ``work_dir/round-RRR/`` (``evaluations.parquet``,
``ensemble.npz``, ``schedule.parquet``), written atomically, under ``work_dir/fingerprint.txt``
(the caller's hash of everything the loop depends on: round files of another fingerprint are a
stale cache and are removed). A rerun loads what is there and computes only what is missing, so a
run killed at any point and rerun gives the uninterrupted run's tables (the evaluator's own
resume, simulate_jobs', covers a round killed mid-simulation).
"""

from __future__ import annotations

import dataclasses
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

import numpy as np
import polars as pl

from quad.columns import NORM_COLUMNS, Q_COLUMNS
from quad.config import RefineConfig
from quad.methods.refine_propose import propose, random_starts
from quad.store.io import TABLE_MAX_BYTES, read_parquet_input, read_stamp, write_parquet_atomic, write_text_atomic


class Evaluator(Protocol):
    def __call__(self, round_index: int, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Q (N, K, 12) at the N nodes' commands -> (norms (N, K, 13), NaN where no result; fell (N, K))."""


class Trainer(Protocol):
    def __call__(self, ensemble, inputs: np.ndarray, targets: np.ndarray, round_index: int):
        """The ensemble retrained on raw inputs (n, 24) and norms (n, 13)."""


Reoptimiser = Callable[[object, pl.DataFrame], pl.DataFrame]
"""(ensemble, grid table with best_*) -> schedule table (node_vx, node_vy, ix, iy, q_* (12), ...)."""


@dataclasses.dataclass
class RefineResult:
    schedule: pl.DataFrame        # the final schedule (the optimise stage's table)
    ensemble: object
    evaluations: pl.DataFrame     # every refinement rollout: round, node, k, node_vx, node_vy, q_*, e_*, fell
    curves: pl.DataFrame          # node_vx, node_vy, round, rollouts_total, best_so_far
    rollouts: int                 # refinement rollouts simulated (all rounds)


def _eval_frame(round_index: int, grid: pl.DataFrame, q: np.ndarray, norms: np.ndarray, fell: np.ndarray
                ) -> pl.DataFrame:
    n, k, _ = q.shape
    node = np.repeat(np.arange(n), k)
    cols = {"round": np.full(n * k, round_index), "node": node, "k": np.tile(np.arange(k), n),
            "node_vx": grid["node_vx"].to_numpy()[node], "node_vy": grid["node_vy"].to_numpy()[node]}
    cols.update({c: q.reshape(n * k, 12)[:, j] for j, c in enumerate(Q_COLUMNS)})
    cols.update({c: norms.reshape(n * k, 13)[:, j] for j, c in enumerate(NORM_COLUMNS)})
    cols["fell"] = fell.reshape(n * k).astype(bool)
    return pl.DataFrame(cols)


def update_best(grid: pl.DataFrame, evaluations: pl.DataFrame) -> pl.DataFrame:
    """The grid table with each node's best seen replaced by a standing refinement rollout that is lower,
    n_rollouts counting them."""
    grid = grid.clone()
    best = {c: grid[f"best_{c}"].cast(pl.Float64).to_numpy().copy() for c in (*Q_COLUMNS, *NORM_COLUMNS)}
    count = grid["n_rollouts"].to_numpy().copy()
    for row in evaluations.filter(~pl.col("fell") & pl.col("e_composite").is_not_nan()).iter_rows(named=True):
        i = row["node"]
        count[i] += 1
        if not np.isfinite(best["e_composite"][i]) or row["e_composite"] < best["e_composite"][i]:
            for c in best:
                best[c][i] = row[c]
    return grid.with_columns(pl.Series("n_rollouts", count),
                             *(pl.Series(f"best_{c}", v) for c, v in best.items()))


def _starts(cfg: RefineConfig, round_index: int, schedule: pl.DataFrame, grid: pl.DataFrame, lo: float, hi: float
            ) -> np.ndarray:
    """(N, 2 + random_starts, 12) ln Q: the schedule's, the best seen (the schedule's where none), random."""
    tuned = np.log(schedule.select(Q_COLUMNS).to_numpy().astype(float))
    seen = grid.select([f"best_{c}" for c in Q_COLUMNS]).cast(pl.Float64).fill_null(np.nan).to_numpy()
    seen = np.where(np.isfinite(seen) & (seen > 0), np.log(np.where(seen > 0, seen, 1.0)), tuned)
    rng = np.random.default_rng([cfg.seed, round_index, 0x5EED])
    rand = random_starts(rng, len(tuned), cfg.random_starts, lo, hi)
    return np.concatenate([tuned[:, None], seen[:, None], rand], axis=1)


def _stamp(work_dir: Path, fingerprint: str) -> None:
    stamp = work_dir / "fingerprint.txt"
    if read_stamp(stamp) == fingerprint:
        return
    for old in work_dir.glob("round-*"):
        shutil.rmtree(old)
    write_text_atomic(stamp, fingerprint + "\n")


def refine_loop(*, cfg: RefineConfig, grid: pl.DataFrame, desired: np.ndarray, ensemble, schedule: pl.DataFrame,
                inputs: np.ndarray, targets: np.ndarray, evaluate: Evaluator, retrain: Trainer,
                reoptimise: Reoptimiser, q_range: tuple[float, float], work_dir: str | Path, fingerprint: str,
                total_before: int, log: Callable[[str], None] = print) -> RefineResult:
    """Run cfg.rounds rounds (module docstring). grid: the grid stage's table (node order = schedule's);
    desired (N, 12); inputs (n, 24) / targets (n, 13): the training rows; total_before: rollouts spent
    before refinement (the collection's), for the budget curve."""
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    _stamp(work_dir, fingerprint)
    lo, hi = float(np.log(q_range[0])), float(np.log(q_range[1]))
    if schedule.select("node_vx", "node_vy").rows() != grid.select("node_vx", "node_vy").rows():
        raise ValueError("refine: the schedule's nodes are not the grid table's (rerun optimise)")
    n = grid.height
    frames: list[pl.DataFrame] = []
    curves = []
    best_so_far = np.full(n, np.inf)
    for r in range(cfg.rounds):
        folder = work_dir / f"round-{r:03d}"
        folder.mkdir(exist_ok=True)
        eval_path, ens_path, sched_path = (folder / "evaluations.parquet", folder / "ensemble.npz",
                                           folder / "schedule.parquet")
        if eval_path.is_file():
            frame = read_parquet_input(eval_path, what="refine round's evaluations", max_bytes=TABLE_MAX_BYTES)
        else:
            starts = _starts(cfg, r, schedule, grid, lo, hi)
            log_q, _ = propose(ensemble, desired, starts, per_node=cfg.per_node, lo=lo, hi=hi, kappa=cfg.kappa,
                               trust_radius=cfg.trust_radius, iterations=cfg.iterations,
                               learning_rate=cfg.learning_rate, min_distance=cfg.min_distance)
            q = np.clip(np.exp(log_q), q_range[0], q_range[1])
            norms, fell = evaluate(r, q)
            frame = _eval_frame(r, grid, q, norms, fell)
            write_parquet_atomic(frame, eval_path)
        frames.append(frame)
        grid = update_best(grid, frame)
        good = frame.filter(pl.col("e_composite").is_not_nan())
        inputs = np.concatenate([inputs, np.concatenate(
            [good.select(Q_COLUMNS).to_numpy(), desired[good["node"].to_numpy()]], axis=1)])
        targets = np.concatenate([targets, good.select(NORM_COLUMNS).to_numpy()])
        if ens_path.is_file() and sched_path.is_file():
            ensemble = ensemble.with_state(ens_path)
            schedule = read_parquet_input(sched_path, what="refine round's schedule", max_bytes=TABLE_MAX_BYTES)
        else:
            ensemble = retrain(ensemble, inputs, targets, r)
            schedule = reoptimise(ensemble, grid)
            ensemble.save_state(ens_path)
            write_parquet_atomic(schedule, sched_path)
        per_node = frame.group_by("node").agg(pl.col("e_composite").fill_nan(None).min()).sort("node")
        seen = np.full(n, np.inf)
        seen[per_node["node"].to_numpy()] = per_node["e_composite"].fill_null(np.inf).to_numpy()
        best_so_far = np.minimum(best_so_far, seen)
        total = total_before + (r + 1) * n * cfg.per_node
        curves.append(pl.DataFrame({"node_vx": grid["node_vx"], "node_vy": grid["node_vy"],
                                    "round": np.full(n, r), "rollouts_total": np.full(n, total),
                                    "best_so_far": best_so_far.copy()}))
        log(f"refine: round {r + 1}/{cfg.rounds}: {frame.height} rollouts, mean best seen {np.mean(seen):.4f}, "
            f"total {total} rollouts")
    return RefineResult(schedule=schedule, ensemble=ensemble, evaluations=pl.concat(frames),
                        curves=pl.concat(curves), rollouts=cfg.rounds * n * cfg.per_node)


def tuner_curves(result: RefineResult, nodes: list[tuple[float, float]], n_grid_nodes: int) -> pl.DataFrame:
    """The refined method's best-so-far at the given nodes in the baselines stage's curve schema
    (node_vx, node_vy, tuner = 'refined', rollouts, best_so_far), ``rollouts`` the method's total
    (collection + refinement so far) per grid node: the rollouts a per-node tuner would have at equal
    total budget over the grid."""
    keys = {(round(x, 6), round(y, 6)) for x, y in nodes}
    c = result.curves.filter(pl.struct("node_vx", "node_vy").map_elements(
        lambda s: (round(s["node_vx"], 6), round(s["node_vy"], 6)) in keys, return_dtype=pl.Boolean))
    return c.select(pl.col("node_vx").cast(pl.Float64), pl.col("node_vy").cast(pl.Float64),
                    pl.lit("refined").alias("tuner"),
                    (pl.col("rollouts_total") // n_grid_nodes).cast(pl.Int64).alias("rollouts"),
                    pl.col("best_so_far").cast(pl.Float64))
