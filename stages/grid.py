"""DVC stage `grid`: best rollout per velocity node, and the analogue of Fig. 1.

    python stages/grid.py PARAMS DATASET_PARQUET GRID_PARQUET FIGURE_PNG
"""

import sys

import polars as pl

from quad.config import load_params
from quad.stage import run_stage
from quad.store.io import DATA_MAX_BYTES, read_parquet_input, write_parquet_atomic
from quad.study.grid import best_per_node, plot_heatmap


def main(params_path: str, dataset_parquet: str, grid_parquet: str, figure_png: str) -> None:
    grid = best_per_node(read_parquet_input(dataset_parquet, what="dataset", max_bytes=DATA_MAX_BYTES),
                        load_params(params_path).grid)
    write_parquet_atomic(grid, grid_parquet)
    plot_heatmap(grid, "best_e_composite", figure_png, title="Best observed composite error per node (Fig. 1)",
                 label="composite error norm")
    empty = grid.filter(pl.col("n_rollouts") == 0).height
    print(f"grid: {grid.height} nodes ({empty} without a standing rollout) -> {grid_parquet}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(run_stage("grid", main, __doc__))
