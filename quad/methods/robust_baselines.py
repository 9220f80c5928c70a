"""Stage `robust_baselines`: the equal-budget tuners on the robust objective, every rollout disturbed.

The tuners of baselines.tuners (random, CMA-ES, BO; their settings, nodes, BO's nodes and search
range: section baselines) tune Q at each of the baselines' nodes with robust.baselines.budget
rollouts each (the robust collection's rollouts per grid node: what the robust surrogate was given),
through quad.methods.baselines.tune_nodes. What differs from stage `baselines`:

- every rollout lasts robust.collect.duration_s and runs under its own disturbance: evaluation e at
  node n draws from robust.disturbances under (derive_seed(robust.baselines.seed, n), e), the same
  draw for every tuner's e-th evaluation at that node (common random numbers across the tuners),
  with the validation's initial joint noise (robust.validate.initial_joint_noise_rad);
- each evaluation is told the per-draw robust loss of robust_tune: L = composite / ē_n if the rollout
  walked, fall_cost if it fell, with ē_n the robust surrogate's mean composite of the manual Q over
  robust_tune's draws at the node (``manual_pred_e_composite`` of data/robust_q.parquet). The tuners
  minimise its expectation, the chance constraint's Lagrangian with the multiplier fall_cost (and
  the CVaR objective at tail 1): a black-box tuner with one noisy value per point cannot hold a
  probability bound itself.

As in stage `baselines`, every round's rollouts are MCAP shards (resumable; the draw in each
rollout's metadata), and a tuner's answer is its best value told: under noise an optimistic pick
that robust_validate measures again on draws of its own.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import polars as pl

from quad.compare.paired_runs import with_noise
from quad.config import Params
from quad.methods.baselines import TunerRollouts, nodes_for, prepare_folder, tune_nodes, tuners_for
from quad.parallel import executor_spec, ray_session
from quad.sampling import derive_seed
from quad.sim.disturbance_draw import DisturbanceDraw, draw_disturbance

ROBUST_TAG = 0xB0B5
"""The last key of a robust tuner rollout's seed (apart from the nominal tuners')."""


def yardstick(robust_q: pl.DataFrame, nodes: list[tuple[float, float]]) -> list[float]:
    """ē_n: the manual Q's predicted mean composite at each node (robust_tune's table)."""
    out = []
    for vx, vy in nodes:
        row = robust_q.filter(((pl.col("node_vx") - vx).abs() < 1e-6) & ((pl.col("node_vy") - vy).abs() < 1e-6))
        if row.height != 1:
            raise ValueError(f"robust_baselines: node ({vx:g}, {vy:g}) is not a node of the robust Q table")
        out.append(float(row["manual_pred_e_composite"][0]))
    return out


def robust_loss(composite: float, fell: bool, reference: float, fall_cost: float) -> float:
    """The per-draw robust loss of one rollout (module docstring)."""
    return fall_cost if fell else composite / reference


def tuner_draw(params: Params) -> Callable[[int, int], DisturbanceDraw]:
    """draw(node, evaluation): the disturbance of a tuner rollout (the same for every tuner)."""
    dist, seed = params.robust.disturbances, params.robust.baselines.seed

    def draw(node: int, evaluation: int) -> DisturbanceDraw:
        return draw_disturbance(dist, seed=derive_seed(seed, node), rollout_id=evaluation)
    return draw


def run_robust_baselines(params: Params, robust_q: pl.DataFrame, out_dir: str | Path, *, log=print
                         ) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Tune every (node, tuner) on the robust loss; (table, curves) as stage baselines' (the table's
    best_composite_seen is the best robust loss told)."""
    folder = Path(out_dir) / "evaluations"
    prepare_folder(folder, params)
    nodes = nodes_for(params)
    ref = yardstick(robust_q, nodes)
    cost = params.robust.tune.fall_cost
    tuners = tuners_for(params, len(nodes), budget=params.robust.baselines.budget)
    rollouts = TunerRollouts(with_noise(params, params.robust.validate.initial_joint_noise_rad),
                             params.robust.collect.duration_s, ROBUST_TAG, tuner_draw(params), "robust_baselines")
    spec = executor_spec(params.collect, params.robust.baselines.workers)
    with ray_session(spec):
        return tune_nodes(params, None, nodes, tuners, folder, spec, log, rollouts,
                          lambda composite, fell, node: robust_loss(composite, fell, ref[node], cost))
