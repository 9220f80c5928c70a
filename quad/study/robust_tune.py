"""Stage `robust_tune`: Q per grid node that walks under the disturbance distribution, through the
robust surrogate (quad.surrogate.robust_model).

Every node and every candidate Q is judged on the same ``robust.tune.samples`` disturbance draws
(:func:`tune_draws`: robust.disturbances under robust.tune.seed; common random numbers, so that two
Q are compared on the same payloads, floors and pushes). At a node with command c, for draw m the
surrogate predicts the norms e_m (13) of a rollout that walks and its fall probability p_m. With
the manual Q's predictions at the same draws as the yardstick (ē: their mean over the draws; y_m,
robust.tune.yardstick: ē_composite (``mean``) or the manual Q's composite at draw m (``draw``)):

- ``chance``: minimise mean_m e_m,composite / y_m subject to mean_m p_m <= max_fall_probability: a
  chance constraint on the fall, stated as a probability over the distribution;
- ``cvar``: minimise the CVaR at robust.tune.cvar_tail of L_m = (1 - p_m) e_m,composite / y_m
  + p_m fall_cost (the mean of the worst cvar_tail share of the draws; a fall costs fall_cost times
  the yardstick). With ``mean`` the tail holds the draws of the largest composites (the heaviest
  payloads), with ``draw`` those where Q does worst against the manual Q on the same disturbance;

under guards on single norms: mean_m e_m,k <= (1 + norm_margin) ē_k for every element k, and (1 +
height_margin) for the height (pz), so that no error a user minds is traded away for the composite.
The constraint and the guards enter as penalty_weight times their squared violations; the table
says, per node, whether each holds at the end. Adam on log Q from the manual Q, projected onto
optimise.q_range after each step (from robust.tune.initial_q_set at every node), with
optimise.smoothness_weight on neighbouring nodes' log Q
(as stage optimise), all nodes together.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import polars as pl
import torch

from quad.columns import NORM_COLUMNS, Q_COLUMNS
from quad.config import Params, q_from_set
from quad.config.fields import STATE_NAMES
from quad.sim.disturbance_draw import DRAW_COLUMNS, draw_disturbance
from quad.study.grid import node_axes
from quad.study.optimise import neighbour_pairs
from quad.surrogate.robust_model import RobustSurrogate, disturbance_features

N_NORMS = len(NORM_COLUMNS)
PZ = STATE_NAMES.index("pz")
MANUAL = "manual"


def tune_draws(params: Params) -> pl.DataFrame:
    """The robust.tune.samples draws (DRAW_COLUMNS) every node and candidate is judged on."""
    t, dist = params.robust.tune, params.robust.disturbances
    rows = [draw_disturbance(dist, seed=t.seed, rollout_id=m).columns() for m in range(t.samples)]
    return pl.DataFrame(rows, schema={c: pl.Float64 for c in DRAW_COLUMNS})


def grid_nodes(params: Params) -> pl.DataFrame:
    """node_vx, node_vy, ix, iy of every grid node (section grid), vx-major."""
    ax, ay = node_axes(params.grid)
    return pl.DataFrame([{"node_vx": float(vx), "node_vy": float(vy), "ix": i, "iy": j}
                         for i, vx in enumerate(ax) for j, vy in enumerate(ay)])


class RobustObjective:
    """The objective of the module docstring over N nodes and M draws; ``terms(log_q (N, 12))`` gives
    (objective (N,), constraint violation (N,), guard violation (N,), norms (N, M, 13), p_fall (N, M))."""

    def __init__(self, params: Params, model: RobustSurrogate, commands: np.ndarray, draws: pl.DataFrame,
                 nominal_friction: float, objective: str | None = None):
        t = params.robust.tune
        self.cfg, self.model, self.objective = t, model, objective or t.objective
        n, m = len(commands), draws.height
        self.n, self.m = n, m
        features = disturbance_features(draws, nominal_friction)                      # (M, 8)
        rest = np.concatenate([np.repeat(commands, m, axis=0), np.tile(features, (n, 1))], axis=1)
        self.rest = torch.as_tensor(rest, dtype=torch.float32)                          # (N M, 10)
        manual = torch.as_tensor(np.log(q_from_set(params, MANUAL)), dtype=torch.float32).expand(n, 12)
        with torch.no_grad():
            norms, p = self.predict(manual)
        self.ref = norms.mean(dim=1)                                                   # (N, 13)
        self.yardstick = norms[..., -1] if t.yardstick == "draw" else self.ref[:, None, -1]   # (N, M) or (N, 1)
        self.ref_p_fall = p.mean(dim=1)
        limit = torch.full((N_NORMS - 1,), 1.0 + t.norm_margin)
        limit[PZ] = 1.0 + t.height_margin
        self.limit = limit

    def predict(self, log_q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """norms (N, M, 13) in their units and p_fall (N, M), differentiable in log_q (N, 12)."""
        out = self.model.unscale(self.model.scaled_from_log_q(log_q.repeat_interleave(self.m, dim=0), self.rest))
        out = out.reshape(self.n, self.m, -1)
        return out[..., :N_NORMS], out[..., N_NORMS]

    def terms(self, log_q: torch.Tensor):
        norms, p = self.predict(log_q)
        rel = norms[..., -1] / self.yardstick
        if self.objective == "chance":
            objective = rel.mean(dim=1)
            violation = torch.relu(p.mean(dim=1) - self.cfg.max_fall_probability)
        else:
            loss = (1.0 - p) * rel + p * self.cfg.fall_cost
            k = max(1, math.ceil(self.cfg.cvar_tail * self.m))
            objective = torch.topk(loss, k, dim=1).values.mean(dim=1)
            violation = torch.zeros_like(objective)
        ratio = norms[..., :-1].mean(dim=1) / self.ref[:, :-1]
        guard = torch.relu(ratio - self.limit).pow(2).sum(dim=1)
        return objective, violation, guard, norms, p


def robust_tune(params: Params, model: RobustSurrogate, nominal_friction: float, *, objective: str | None = None,
                draws: pl.DataFrame | None = None, log: Callable[[str], None] = print,
                tag: str = "robust_tune") -> tuple[pl.DataFrame, dict]:
    """(a Q table: node_vx, node_vy, ix, iy, q_* (12), predictions and checks per node; metrics).

    draws (DRAW_COLUMNS): what every node and candidate is judged on (default :func:`tune_draws`);
    tag: the progress lines' prefix."""
    t, o = params.robust.tune, params.optimise
    torch.manual_seed(t.seed)
    torch.use_deterministic_algorithms(True)
    nodes = grid_nodes(params)
    commands = nodes.select("node_vx", "node_vy").to_numpy().astype(float)
    goal = RobustObjective(params, model, commands, tune_draws(params) if draws is None else draws, nominal_friction,
                           objective)
    for p in model.network.parameters():             # the surrogate is frozen: only log Q moves
        p.requires_grad_(False)
    lo, hi = math.log(o.q_range[0]), math.log(o.q_range[1])
    start = np.clip(np.log(q_from_set(params, t.initial_q_set)), lo, hi)
    log_q = torch.tensor(np.tile(start, (goal.n, 1)), dtype=torch.float32, requires_grad=True)
    pairs = torch.as_tensor(neighbour_pairs(nodes["ix"].to_numpy(), nodes["iy"].to_numpy()))
    optimiser = torch.optim.Adam([log_q], lr=t.learning_rate)

    def loss_of(terms) -> torch.Tensor:
        objective_n, violation, guard = terms[:3]
        smooth = ((log_q[pairs[:, 0]] - log_q[pairs[:, 1]]) ** 2).sum(dim=1).mean() if len(pairs) else 0.0
        return (objective_n + t.penalty_weight * (violation ** 2 + guard)).mean() + o.smoothness_weight * smooth

    for step in range(1, t.iterations + 1):
        optimiser.zero_grad()
        terms = goal.terms(log_q)
        loss_of(terms).backward()
        optimiser.step()
        with torch.no_grad():
            log_q.clamp_(lo, hi)
        if step % max(1, t.iterations // 5) == 0 or step == 1:
            log(f"{tag}: step {step}: objective {float(terms[0].detach().mean()):.4f}, fall constraint "
                f"violated at {int((terms[1] > 0).sum())} of {goal.n} nodes, guards at {int((terms[2] > 0).sum())}")
    q = np.clip(np.exp(log_q.detach().numpy().astype(float)), o.q_range[0], o.q_range[1])
    with torch.no_grad():
        objective_n, violation, guard, norms, p = goal.terms(torch.as_tensor(np.log(q), dtype=torch.float32))
    mean_norms = norms.mean(dim=1).numpy().astype(float)
    table = nodes.with_columns(
        *(pl.Series(c, q[:, j]) for j, c in enumerate(Q_COLUMNS)),
        *(pl.Series(f"pred_{c}", mean_norms[:, j]) for j, c in enumerate(NORM_COLUMNS)),
        pl.Series("pred_p_fall", p.mean(dim=1).numpy().astype(float)),
        pl.Series("manual_pred_e_composite", goal.ref[:, -1].numpy().astype(float)),
        pl.Series("manual_pred_e_pz", goal.ref[:, PZ].numpy().astype(float)),
        pl.Series("manual_pred_p_fall", goal.ref_p_fall.numpy().astype(float)),
        pl.Series("objective", objective_n.numpy().astype(float)),
        pl.Series("constraint_ok", (violation <= 1e-6).numpy()),
        pl.Series("guards_ok", (guard <= 1e-6).numpy()))
    reduction = 100.0 * (1.0 - table["pred_e_composite"] / table["manual_pred_e_composite"])
    metrics = {"objective": goal.objective, "nodes": goal.n, "draws": goal.m,
               "pred_reduction_vs_manual_pct_mean": float(reduction.mean()),
               "pred_p_fall_mean": float(table["pred_p_fall"].mean()),
               "manual_pred_p_fall_mean": float(table["manual_pred_p_fall"].mean()),
               "nodes_constraint_ok": int(table["constraint_ok"].sum()),
               "nodes_guards_ok": int(table["guards_ok"].sum())}
    return table, metrics
