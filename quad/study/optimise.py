"""Stage `optimise` (§IV-E): Q per velocity node by back-propagation through the frozen network.

All nodes are optimised together. The variables are log Q (nodes, 12), all starting from one
constant Q (optimise.initial_q_set, default Table II's manual Q); every Adam step is followed by
a projection onto [log lo, log hi] of optimise.q_range (the sampled domain, where the network
has seen data). The loss, in the network's scaled output units, is

- ``match_best`` (the paper): the mean over nodes with a best rollout of the squared distance
  between the predicted 13 outputs (12 norms + composite) and the node's best rollout's;
- ``composite``: the mean predicted composite over all nodes;

plus ``uncertainty_weight`` times the mean over nodes of the members' standard deviation of the scaled
composite, when the model is an ensemble (quad.surrogate.ensemble; its mean is what is optimised),
plus ``smoothness_weight`` times the mean squared log-Q difference between neighbouring nodes
(4-neighbourhood), so that Q changes smoothly with the command. Nodes without a best rollout
feel only the smoothness term (they follow their neighbours).
"""

from __future__ import annotations

import numpy as np
import polars as pl
import torch

from quad.columns import NORM_COLUMNS, Q_COLUMNS, desired_state
from quad.config import OptimiseConfig, Params, q_from_set
from quad.surrogate.ensemble import Ensemble
from quad.surrogate.network import Surrogate


def neighbour_pairs(ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
    """(P, 2) row indices of nodes that are grid neighbours (differ by one in ix or in iy)."""
    where = {(int(a), int(b)): i for i, (a, b) in enumerate(zip(ix, iy, strict=True))}
    pairs = [(i, where[(a + da, b + db)]) for (a, b), i in where.items()
             for da, db in ((1, 0), (0, 1)) if (a + da, b + db) in where]
    return np.array(pairs, dtype=int).reshape(-1, 2)


def optimise(params: Params, grid: pl.DataFrame, model: Surrogate | Ensemble, cfg: OptimiseConfig, *,
             log=print) -> tuple[pl.DataFrame, dict]:
    """Returns (a frame per node: node_vx, node_vy, ix, iy, q_* (12), pred_e_* (13), initial_pred_e_composite,
    best_e_composite), metrics."""
    n = grid.height
    desired = np.stack([desired_state(params, vx, vy) for vx, vy in grid.select("node_vx", "node_vy").iter_rows()])
    q0 = np.array(q_from_set(params, cfg.initial_q_set))
    lo, hi = np.log(cfg.q_range[0]), np.log(cfg.q_range[1])
    log_q = torch.tensor(np.clip(np.tile(np.log(q0), (n, 1)), lo, hi), dtype=torch.float32, requires_grad=True)
    d = torch.as_tensor(desired, dtype=torch.float32)
    best_cols = [f"best_{c}" for c in NORM_COLUMNS]
    has_best = grid["n_rollouts"].to_numpy() > 0
    target = np.nan_to_num(grid.select(best_cols).cast(pl.Float64).fill_null(0.0).to_numpy())
    target_t = torch.as_tensor(model.scale(target), dtype=torch.float32)
    mask = torch.as_tensor(has_best, dtype=torch.float32)[:, None]
    pairs = torch.as_tensor(neighbour_pairs(grid["ix"].to_numpy(), grid["iy"].to_numpy()))
    for p in model.network.parameters():
        p.requires_grad_(False)
    if cfg.objective == "match_best" and not has_best.any():
        raise ValueError("optimise: no node has a best rollout to match (objective match_best)")
    optimiser = torch.optim.Adam([log_q], lr=cfg.learning_rate)

    pessimism = cfg.uncertainty_weight if hasattr(model, "composite_stats") else 0.0

    def losses() -> tuple[torch.Tensor, torch.Tensor]:
        scaled = model.scaled_from_log_q(log_q, d)
        if cfg.objective == "match_best":
            fit = (((scaled - target_t) ** 2) * mask).sum() / (mask.sum() * scaled.shape[1])
        else:
            fit = scaled[:, -1].mean()
        if pessimism > 0:   # the members' std of the composite (Ensemble.composite_stats), in scaled units
            fit = fit + pessimism * (model.composite_stats(log_q, d)[1] / model._scale[-1]).mean()
        smooth = ((log_q[pairs[:, 0]] - log_q[pairs[:, 1]]) ** 2).sum(dim=1).mean() if len(pairs) else 0.0 * fit
        return fit, smooth

    with torch.no_grad():
        initial = model.unscale(model.scaled_from_log_q(log_q, d)).numpy().astype(float)
    for step in range(1, cfg.iterations + 1):
        optimiser.zero_grad()
        fit, smooth = losses()
        (fit + cfg.smoothness_weight * smooth).backward()
        optimiser.step()
        with torch.no_grad():
            log_q.clamp_(lo, hi)
        if step % max(1, cfg.iterations // 5) == 0 or step == 1:
            log(f"optimise: step {step}: fit {float(fit.detach()):.5f}, smoothness {float(smooth.detach()):.4f}")
    with torch.no_grad():
        fit, smooth = losses()
        predicted = model.unscale(model.scaled_from_log_q(log_q, d)).numpy().astype(float)
    # float32 log Q: exp() can land a hair outside the range; the table holds Q inside it.
    q = np.clip(np.exp(log_q.detach().numpy().astype(float)), cfg.q_range[0], cfg.q_range[1])
    out = grid.select("node_vx", "node_vy", "ix", "iy").with_columns(
        *(pl.Series(c, q[:, j]) for j, c in enumerate(Q_COLUMNS)),
        *(pl.Series(f"pred_{c}", predicted[:, j]) for j, c in enumerate(NORM_COLUMNS)),
        pl.Series("initial_pred_e_composite", initial[:, -1]),
        grid["best_e_composite"].cast(pl.Float64).alias("best_e_composite"))
    metrics = {"objective": cfg.objective, "final_fit_loss": float(fit), "final_smoothness": float(smooth),
               "pred_composite_initial_mean": float(initial[:, -1].mean()),
               "pred_composite_optimised_mean": float(predicted[:, -1].mean()),
               "nodes": n, "nodes_with_best": int(has_best.sum())}
    return out, metrics
