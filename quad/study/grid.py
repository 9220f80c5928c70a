"""Stage `grid` (§IV-D): velocity nodes, each rollout at its nearest node, the best rollout per node.

Nodes: vx_lo + i * step for i = 0 .. round((vx_hi - vx_lo) / step), the same in vy (the paper's
ranges at 0.1 m/s give 15 x 13 = 195 nodes). A rollout belongs to the node nearest its command
(ties go to the lower index). Per node the best rollout is the one with the lowest composite
among those that did not fall; its Q and norms are the node's. A node that no standing rollout
reached has n_rollouts = 0 and null best values (the optimise stage then leans on its neighbours).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from quad.columns import NORM_COLUMNS, Q_COLUMNS
from quad.config import GridConfig


def node_axes(cfg: GridConfig) -> tuple[np.ndarray, np.ndarray]:
    """Node coordinates (nx,), (ny,) in m/s."""
    axes = []
    for lo, hi in (cfg.vx_range_mps, cfg.vy_range_mps):
        n = round((hi - lo) / cfg.step_mps) + 1
        axes.append(np.round(lo + cfg.step_mps * np.arange(n), 9))
    return axes[0], axes[1]


def nearest_node(values: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Index of the nearest node on a regular axis for each value (clipped to the axis)."""
    step = axis[1] - axis[0] if len(axis) > 1 else 1.0
    return np.clip(np.floor((np.asarray(values) - axis[0]) / step + 0.5), 0, len(axis) - 1).astype(int)


def best_per_node(dataset: pl.DataFrame, cfg: GridConfig) -> pl.DataFrame:
    """One row per node (ix, iy order): node_vx, node_vy, ix, iy, n_rollouts, best_rollout_id,
    best_q_* (12), best_e_* (13)."""
    vx_axis, vy_axis = node_axes(cfg)
    standing = dataset.filter(~pl.col("fell"))
    frame = standing.with_columns(pl.Series("ix", nearest_node(standing["d_vx"].to_numpy(), vx_axis)),
                                  pl.Series("iy", nearest_node(standing["d_vy"].to_numpy(), vy_axis)))
    best = (frame.sort(["e_composite", "rollout_id"])
            .group_by(["ix", "iy"], maintain_order=True)
            .agg(pl.len().alias("n_rollouts"), pl.col("rollout_id").first().alias("best_rollout_id"),
                 *(pl.col(c).first().alias(f"best_{c}") for c in (*Q_COLUMNS, *NORM_COLUMNS))))
    nodes = pl.DataFrame({"ix": np.repeat(np.arange(len(vx_axis)), len(vy_axis)),
                          "iy": np.tile(np.arange(len(vy_axis)), len(vx_axis))},
                         schema={"ix": pl.Int64, "iy": pl.Int64})
    nodes = nodes.with_columns(pl.Series("node_vx", vx_axis[nodes["ix"].to_numpy()]),
                               pl.Series("node_vy", vy_axis[nodes["iy"].to_numpy()]))
    best = best.with_columns(pl.col("ix").cast(pl.Int64), pl.col("iy").cast(pl.Int64))
    out = nodes.join(best, on=["ix", "iy"], how="left").with_columns(pl.col("n_rollouts").fill_null(0).cast(pl.Int64))
    return out.select(["node_vx", "node_vy", "ix", "iy", "n_rollouts", "best_rollout_id",
                       *(f"best_{c}" for c in (*Q_COLUMNS, *NORM_COLUMNS))]).sort(["ix", "iy"])


def node_image(grid: pl.DataFrame, column: str) -> np.ndarray:
    """A per-node column as an image (ny, nx) (vy rows, vx columns), NaN where null."""
    nx, ny = int(grid["ix"].max()) + 1, int(grid["iy"].max()) + 1
    image = np.full((ny, nx), np.nan)
    values = grid[column].cast(pl.Float64).fill_null(np.nan).to_numpy()
    image[grid["iy"].to_numpy(), grid["ix"].to_numpy()] = values
    return image


def plot_heatmap(grid: pl.DataFrame, column: str, path: str, *, title: str, label: str, cmap: str = "viridis",
                 symmetric: bool = False) -> None:
    """Top view of a per-node value over (vx, vy), as a PNG (the analogue of Fig. 1)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    image = node_image(grid, column)
    vx, vy = np.unique(grid["node_vx"].to_numpy()), np.unique(grid["node_vy"].to_numpy())
    half = (vx[1] - vx[0]) / 2 if len(vx) > 1 else 0.05
    extent = (vx[0] - half, vx[-1] + half, vy[0] - half, vy[-1] + half)
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=110)
    kwargs = {}
    if symmetric:
        bound = float(np.nanmax(np.abs(image))) if np.isfinite(image).any() else 1.0
        kwargs = {"vmin": -bound, "vmax": bound}
    im = ax.imshow(image, origin="lower", extent=extent, cmap=cmap, aspect="auto", **kwargs)
    fig.colorbar(im, ax=ax, label=label)
    ax.set_xlabel("commanded vx (m/s)")
    ax.set_ylabel("commanded vy (m/s)")
    ax.set_title(title)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)
