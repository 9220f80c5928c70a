"""The refine stage on rollouts: its evaluator (the collection's jobs API), trainer, re-optimiser and entry point.

- :class:`RolloutEvaluator`: round r's proposal k at node n is the rollout job with id
  ``n * per_node + k``, Q the proposal, the node's exact command, the collection's duration and
  initial condition (so the new rows are like the dataset's), and simulator seed
  derive_seed(refine.seed, r, n, k); simulated on the collection's executor (collect.executor,
  refine.workers; one Ray session for all rounds) by quad.store.shards.simulate_jobs into
  ``OUT/rounds/round-RRR/rollouts`` (MCAP shards + index, resumable, locked, verified; inside the loop's
  fingerprinted round folder, so that other params or inputs start afresh), and its norms read
  back from the shards as the dataset stage reads them (quad.study.dataset.shard_rows).
- the trainer: every member warm-started (quad.surrogate.bootstrap.fine_tune), with the train
  stage's batch size and thread count;
- the re-optimiser: quad.study.optimise.optimise through the ensemble mean, with optimise's
  params but ``refine.objective``.

:func:`run_refine` is the stage: training rows = the dataset's train split (train.include_fallen
as in the train stage), the initial ensemble from the train stage's model, the optimise stage's
schedule to start from; trained: the train stage's ensemble (quad.surrogate.ensemble).
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import polars as pl
import torch

from quad.columns import INPUT_COLUMNS, NORM_COLUMNS, Q_COLUMNS, desired_state
from quad.config import Params
from quad.methods.refine import RefineResult, refine_loop
from quad.parallel import executor_spec, ray_session
from quad.sampling import derive_seed
from quad.sim.rollout import rollout
from quad.store.io import DATA_MAX_BYTES, input_sha256
from quad.store.rollout_jobs import RolloutJob, rollout_fingerprint, work_fingerprint
from quad.store.shards import simulate_jobs
from quad.study.dataset import ShardJob, shard_rows
from quad.study.optimise import optimise
from quad.surrogate.bootstrap import bootstrap_members, fine_tune
from quad.surrogate.ensemble import Ensemble


@dataclasses.dataclass
class RolloutEvaluator:
    params: Params
    commands: np.ndarray          # (N, 2) vx, vy in m/s
    folder: Path                  # the loop's work folder (OUT/rounds)
    rollout_fn: object = rollout
    log: object = print

    def __call__(self, round_index: int, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, r = self.params, self.params.refine
        n, k, _ = q.shape
        jobs = [RolloutJob(node * k + j, tuple(q[node, j].tolist()), float(self.commands[node, 0]),
                           float(self.commands[node, 1]), derive_seed(r.seed, round_index, node, j, 0x2EF),
                           p.collect.duration_s) for node in range(n) for j in range(k)]
        out = self.folder / f"round-{round_index:03d}" / "rollouts"
        done = simulate_jobs(p, jobs, out, spec=executor_spec(p.collect, r.workers),
                             shard_size=r.shard_size, rollout_fn=self.rollout_fn, log=self.log, stage="refine")
        index = done.index
        norms = np.full((n * k, 13), np.nan)
        fell = np.zeros(n * k, dtype=bool)
        fp = rollout_fingerprint(p)
        stepped = index.filter(pl.col("status") != "error")
        for (name,), group in sorted(stepped.group_by("shard"), key=lambda g: g[0]):
            for row in shard_rows(ShardJob(out / name, p, fp, tuple(group.to_dicts()))):
                norms[row["rollout_id"]] = [row[c] for c in NORM_COLUMNS]
                fell[row["rollout_id"]] = row["fell"]
        return norms.reshape(n, k, 13), fell.reshape(n, k)


def fingerprint(params: Params, *files: str | Path) -> str:
    """Hash of the params (but worker counts), the rollout fingerprint and the input files' bytes."""
    p = dataclasses.replace(params, refine=dataclasses.replace(params.refine, workers=0))
    h = hashlib.sha256(f"{p!r}|{work_fingerprint(params)}".encode())
    for f in files:
        h.update(bytes.fromhex(input_sha256(f, what="input of refine", max_bytes=DATA_MAX_BYTES)))
    return h.hexdigest()


def training_rows(params: Params, dataset: pl.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    frame = dataset.filter(pl.col("split") == "train")
    if not params.train.include_fallen:
        frame = frame.filter(~pl.col("fell"))
    return frame.select(INPUT_COLUMNS).to_numpy().astype(float), frame.select(NORM_COLUMNS).to_numpy().astype(float)


def run_refine(params: Params, dataset: pl.DataFrame, grid: pl.DataFrame, trained: Ensemble,
               optimised: pl.DataFrame, out_dir: str | Path, *, fingerprint_of: str, rollout_fn=rollout,
               log=print) -> RefineResult:
    """The stage (module docstring); fingerprint_of: the caller's hash of params and inputs."""
    r, t = params.refine, params.train
    torch.set_num_threads(r.threads)
    out_dir = Path(out_dir)
    inputs, targets = training_rows(params, dataset)
    if len(inputs) == 0:
        raise ValueError("refine: the dataset has no training rows")
    grid = grid.sort("ix", "iy")
    optimised = optimised.sort("ix", "iy")
    commands = grid.select("node_vx", "node_vy").to_numpy().astype(float)
    desired = np.stack([desired_state(params, vx, vy) for vx, vy in commands])
    initial = bootstrap_members(trained, r.ensemble, inputs, targets, epochs=r.epochs,
                                learning_rate=r.train_learning_rate, batch_size=t.batch_size, seed=r.seed,
                                threads=r.threads, replay_rows=r.replay_rows)
    opt_cfg = dataclasses.replace(params.optimise, objective=r.objective)

    def retrain(ensemble, x, y, round_index):
        return fine_tune(ensemble, x, y, epochs=r.epochs, learning_rate=r.train_learning_rate,
                         batch_size=t.batch_size, seed=r.seed, round_index=round_index, threads=r.threads,
                         new_rows=len(x) - len(inputs), replay_rows=r.replay_rows)

    def reoptimise(ensemble, g):
        table, _ = optimise(params, g, ensemble, opt_cfg, log=lambda line: None)
        return table

    evaluator = RolloutEvaluator(params, commands, out_dir / "rounds", rollout_fn=rollout_fn, log=log)
    schedule = optimised.select("node_vx", "node_vy", "ix", "iy", *Q_COLUMNS)
    with ray_session(executor_spec(params.collect, r.workers)):     # one Ray session for all rounds
        return refine_loop(cfg=r, grid=grid, desired=desired, ensemble=initial, schedule=schedule, inputs=inputs,
                           targets=targets, evaluate=evaluator, retrain=retrain, reoptimise=reoptimise,
                           q_range=params.optimise.q_range, work_dir=out_dir / "rounds", fingerprint=fingerprint_of,
                           total_before=params.collect.rollouts, log=log)
