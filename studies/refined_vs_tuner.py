"""Per-node comparison of two validated methods (default: refined against cmaes) on the committed validation.

    .venv/bin/python studies/refined_vs_tuner.py [--method refined] [--against cmaes] [--nodes NODES_PARQUET]
                                               [--against-nodes NODES_PARQUET]

Reads NODES_PARQUET (default data/validation/nodes.parquet: the validate stage's paired seeds), takes the nodes
where both methods ran (not the paper-node repeats), and prints per node the mean composite reduction of
``method`` against ``against`` with its 95 % bootstrap CI (quad.compare.stats), the count of nodes
whose CI lies above / below / across 0, and the grid mean with its two-stage CI.

--against-nodes takes ``against``'s rows from another run's table (for example a `dvc exp run` variant's
method against this run's tuner). The pairing stays valid across runs with the same validate params: a
validation seed's simulator seed is a function of (validate.seed, k) only (quad.study.validate).
"""

import argparse

import numpy as np
import polars as pl

from quad.compare import stats


def paired(table: pl.DataFrame, method: str, against: str, against_table: pl.DataFrame | None = None
           ) -> tuple[list[tuple[float, float]], np.ndarray]:
    """Nodes where both ran, and the per-seed reductions (n_nodes, n_seeds) in % (positive: method better).
    against_table: where ``against``'s rows are (default: ``table``)."""
    if against_table is not None:      # the other run's rows renamed: the same method may be on both sides
        other = against_table.filter(pl.col("method") == against).with_columns(method=pl.lit(f"{against} (other)"))
        table = pl.concat([table.filter(pl.col("method") == method), other], how="diagonal_relaxed")
        against = f"{against} (other)"
    rows = table.filter(~pl.col("paper_node") & pl.col("method").is_in([method, against]))
    nodes, diffs = [], []
    for (vx, vy), group in rows.group_by(["node_vx", "node_vy"], maintain_order=True):
        a = group.filter(pl.col("method") == method).sort("seed_index")["e_composite"].to_numpy()
        b = group.filter(pl.col("method") == against).sort("seed_index")["e_composite"].to_numpy()
        if a.size and a.size == b.size:
            nodes.append((vx, vy))
            diffs.append(stats.reduction_pct(b, a))
    return nodes, np.array(diffs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="refined")
    ap.add_argument("--against", default="cmaes")
    ap.add_argument("--nodes", default="data/validation/nodes.parquet")
    ap.add_argument("--against-nodes", default="", help="another run's nodes.parquet for --against's rows")
    args = ap.parse_args()
    other = pl.read_parquet(args.against_nodes) if args.against_nodes else None
    nodes, d = paired(pl.read_parquet(args.nodes), args.method, args.against, other)
    if not nodes:
        raise SystemExit(f"no node has both {args.method} and {args.against}")
    per_node = stats.node_ci(d)
    print(f"{args.method} against {args.against}: composite reduction per node (%, 95 % CI over {d.shape[1]} seeds)")
    for (vx, vy), m, lo, hi in zip(nodes, per_node.mean, per_node.lo, per_node.hi, strict=True):
        print(f"  ({vx:+.1f}, {vy:+.1f})  {m:+6.1f} [{lo:+6.1f}, {hi:+6.1f}]")
    counts = stats.ci_counts(per_node)
    grid = stats.grid_ci(d)
    print(f"nodes: {len(nodes)}; CI above 0: {counts['above']}, below 0: {counts['below']}, "
          f"across 0: {counts['straddling']}; not worse: {counts['above'] + counts['straddling']}")
    print(f"grid mean {grid.mean:+.1f} % [{grid.lo:+.1f}, {grid.hi:+.1f}]")


if __name__ == "__main__":
    main()
