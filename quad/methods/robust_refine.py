"""Stage `robust_refine`: the robust surrogate as a model-based optimiser, every rollout disturbed.

The one-shot robust schedule (stage robust_tune) trusts the surrogate where the collection's
random Q rarely went: near the tuned Q. Each of robust.refine.rounds rounds simulates, at every
grid node, the current tuned Q and per_node - 1 proposals around it (ln Q + N(0, spread) per
element, clipped to optimise.q_range; drawn from (robust.refine.seed, round, node)), each rollout
under its own disturbance from robust.disturbances and of the robust collection's length; adds
their rows (norms, fall label, draw) to the training split; warm-starts the surrogate on the grown
split (quad.study.robust_train.train_robust with ``init``, robust.refine.epochs); and tunes the
schedule again through it (quad.study.robust_tune, the same objective and guards). So the same
rules hold as for the tuners of stage robust_baselines: the robust objective, rollouts under their
own draws, and a budget counted (the collection's and these rollouts).

Round r's rollouts are MCAP shards in ``OUT/round-RRR`` (quad.store.shards.simulate_jobs:
resumable, verified; each rollout's draw in its metadata), under a fingerprint of the params, the
code and the input files: a rerun keeps them, other inputs start afresh.
"""

from __future__ import annotations

import dataclasses
import hashlib
import shutil
from pathlib import Path

import numpy as np
import polars as pl

from quad.columns import Q_COLUMNS
from quad.config import Params
from quad.parallel import executor_spec, ray_session
from quad.sampling import derive_seed
from quad.sim.disturbance_draw import draw_disturbance
from quad.store.io import DATA_MAX_BYTES, input_sha256, read_stamp, write_text_atomic
from quad.store.rollout_jobs import RolloutJob, rollout_fingerprint, work_fingerprint
from quad.store.shards import simulate_jobs
from quad.study.dataset import ShardJob, shard_rows
from quad.study.robust_train import train_robust
from quad.study.robust_tune import robust_tune
from quad.surrogate.robust_model import RobustSurrogate

SHARD_SIZE = 250
PROPOSAL_TAG, DRAW_TAG, SIM_TAG = 0x9A, 0x9B, 0x9C


def proposals(params: Params, table: pl.DataFrame, round_index: int) -> np.ndarray:
    """(N, per_node, 12) Q per node of ``table`` (node order): its Q, then per_node - 1 around it."""
    r, (lo, hi) = params.robust.refine, params.optimise.q_range
    log_q = np.log(table.select(Q_COLUMNS).to_numpy().astype(float))
    out = np.empty((len(log_q), r.per_node, 12))
    for n, centre in enumerate(log_q):
        rng = np.random.default_rng(derive_seed(r.seed, round_index, n, PROPOSAL_TAG))
        out[n, 0] = centre
        out[n, 1:] = centre + rng.normal(0.0, r.spread, size=(r.per_node - 1, 12))
    return np.clip(np.exp(out), lo, hi)


def round_jobs(params: Params, q: np.ndarray, commands: np.ndarray, round_index: int) -> list[RolloutJob]:
    """Rollout node * per_node + j: Q q[node, j] at the node's command, under its own draw."""
    r, dist = params.robust.refine, params.robust.disturbances
    k = q.shape[1]
    draw_seed = derive_seed(r.seed, round_index, DRAW_TAG)
    return [RolloutJob(node * k + j, tuple(q[node, j].tolist()), float(commands[node, 0]), float(commands[node, 1]),
                       derive_seed(r.seed, round_index, node, j, SIM_TAG), params.robust.collect.duration_s,
                       draw_disturbance(dist, seed=draw_seed, rollout_id=node * k + j))
            for node in range(len(q)) for j in range(k)]


def simulate_round(params: Params, jobs: list[RolloutJob], folder: Path, log) -> pl.DataFrame:
    """The dataset rows (split ``train``) of a round's rollouts with steps, simulated or kept in folder."""
    rp = params.robust_collection()
    spec = executor_spec(params.collect, params.robust.refine.workers)
    index = simulate_jobs(rp, jobs, folder, spec=spec, shard_size=SHARD_SIZE, log=log, stage="robust_refine").index
    fp = rollout_fingerprint(rp)
    rows = []
    for (name,), group in sorted(index.filter(pl.col("status") != "error").group_by("shard"), key=lambda g: g[0]):
        rows += shard_rows(ShardJob(folder / name, rp, fp, tuple(group.to_dicts())))
    return pl.DataFrame(rows).with_columns(pl.lit("train").alias("split"))


def fingerprint(params: Params, *files: str | Path) -> str:
    """Hash of the params (but worker counts), the rollout fingerprint and the input files' bytes."""
    p = dataclasses.replace(params, robust=dataclasses.replace(
        params.robust, refine=dataclasses.replace(params.robust.refine, workers=0)))
    h = hashlib.sha256(f"{p!r}|{work_fingerprint(params)}".encode())
    for f in files:
        h.update(bytes.fromhex(input_sha256(f, what="input of robust_refine", max_bytes=DATA_MAX_BYTES)))
    return h.hexdigest()


def run_robust_refine(params: Params, dataset: pl.DataFrame, model: RobustSurrogate, table: pl.DataFrame,
                      out_dir: str | Path, *, nominal_friction: float, fingerprint_of: str, log=print
                      ) -> tuple[pl.DataFrame, RobustSurrogate, dict]:
    """(the refined robust Q table, the warm-started surrogate, metrics per round)."""
    r = params.robust.refine
    out = Path(out_dir)
    if out.is_dir() and read_stamp(out / "fingerprint.txt") != fingerprint_of:
        shutil.rmtree(out)                        # rounds of other params, code or inputs
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "fingerprint.txt", fingerprint_of + "\n")
    table = table.sort("ix", "iy")
    commands = table.select("node_vx", "node_vy").to_numpy().astype(float)
    train_cfg = dataclasses.replace(params.train, max_epochs=r.epochs, patience=r.epochs)
    frame = dataset
    rounds = []
    with ray_session(executor_spec(params.collect, r.workers)):
        for k in range(r.rounds):
            jobs = round_jobs(params, proposals(params, table, k), commands, k)
            rows = simulate_round(params, jobs, out / f"round-{k:03d}", log)
            frame = pl.concat([frame, rows.select(frame.columns)], how="vertical_relaxed")
            model, _, train_metrics = train_robust(frame, train_cfg, fall_weight=params.robust.train.fall_weight,
                                                   nominal_friction=nominal_friction, init=model,
                                                   log=lambda line: None)
            table, tune_metrics = robust_tune(params, model, nominal_friction, log=lambda line: None)
            table = table.sort("ix", "iy")
            tuned = rows.filter(pl.col("rollout_id") % r.per_node == 0)      # the tuned Q of the round
            rounds.append({"round": k, "rollouts": len(jobs), "falls": int(rows["fell"].sum()),
                           "tuned_q_falls": int(tuned["fell"].sum()), "tuned_q_rollouts": tuned.height,
                           "val_loss": train_metrics["val_loss"], **{f"tune_{a}": b for a, b in tune_metrics.items()}})
            log(f"robust_refine: round {k}: {len(jobs)} rollouts, {rounds[-1]['falls']} fell "
                f"({rounds[-1]['tuned_q_falls']} of the tuned Q's {tuned.height}); predicted reduction "
                f"{tune_metrics['pred_reduction_vs_manual_pct_mean']:+.1f} %")
    metrics = {"rounds": rounds, "rollouts_refinement": sum(x["rollouts"] for x in rounds),
               "rollouts_total": params.robust.collect.rollouts + sum(x["rollouts"] for x in rounds)}
    return table, model, metrics
