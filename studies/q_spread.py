"""How much Q matters in a collection: the composite's spread over random Q near each grid node.

    .venv/bin/python studies/q_spread.py [DATASET_PARQUET ...] [--step 0.1]

For each dataset (default: data/dataset.parquet), every rollout is assigned to the grid node nearest
its command (a --step m/s grid, as the grid stage's); per node it takes the composites of the random
Q drawn there (Q_ii ~ U[0.1, 100], the collection's) and prints, averaged over nodes: the rollouts per
node, the fall fraction, the median composite, the best (minimum), the best's gap below the median
(%), the 10th-percentile's gap below the median (%), and std/mean (%). A collection where these gaps
are small is one where tuning Q can win little. Reads only the dataset; seconds.
"""

from __future__ import annotations

import argparse

import polars as pl


def spread(dataset: pl.DataFrame, step: float) -> dict:
    """The module docstring's figures, mean over nodes (dict of floats)."""
    rows = dataset.with_columns((pl.col("d_vx") / step).round().alias("ix"),
                                (pl.col("d_vy") / step).round().alias("iy"))
    per = rows.group_by("ix", "iy").agg(
        pl.len().alias("n"), pl.col("fell").mean().alias("fell"),
        pl.col("e_composite").median().alias("median"), pl.col("e_composite").min().alias("best"),
        pl.col("e_composite").quantile(0.1).alias("p10"),
        (pl.col("e_composite").std() / pl.col("e_composite").mean()).alias("cv"))
    per = per.with_columns((100 * (pl.col("median") - pl.col("best")) / pl.col("median")).alias("best_gap"),
                           (100 * (pl.col("median") - pl.col("p10")) / pl.col("median")).alias("p10_gap"))
    return {"nodes": per.height, **{c: float(per[c].mean()) for c in ("n", "fell", "median", "best", "best_gap",
                                                                     "p10_gap", "cv")}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("datasets", nargs="*", default=["data/dataset.parquet"])
    ap.add_argument("--step", type=float, default=0.1)
    args = ap.parse_args()
    print("| dataset | nodes | rollouts a node | fell | median composite | best | best below median % "
          "| p10 below median % | std/mean % |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for path in args.datasets:
        s = spread(pl.read_parquet(path, columns=["d_vx", "d_vy", "fell", "e_composite"]), args.step)
        print(f"| {path} | {s['nodes']} | {s['n']:.0f} | {100 * s['fell']:.2f} % | {s['median']:.3f} | {s['best']:.3f} "
              f"| {s['best_gap']:.1f} | {s['p10_gap']:.1f} | {100 * s['cv']:.1f} |")


if __name__ == "__main__":
    main()
