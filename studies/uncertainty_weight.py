"""How optimise.uncertainty_weight was chosen: the validated composite of the tuned Q per pessimism weight.

    .venv/bin/python studies/uncertainty_weight.py [--weights 0 0.25 0.5 1 2 4] [--seeds 4]

For each weight it runs the optimise stage's function on the pipeline's data/grid.parquet and
data/ensemble (optimise.uncertainty_weight = w, every other field as in params.yaml), then
simulates the tuned Q at every grid node on the first --seeds validation seeds (the validate
stage's own rollout, quad.study.validate.validation_run) and pairs them, seed by seed, with the
manual Q's rollouts of data/validation/nodes.parquet (the same seeds and initial condition).
Prints per weight: the ensemble's mean predicted composite and mean member std over the grid,
the grid mean reduction against manual with its two-stage bootstrap CI, nodes with a CI above /
below 0, and the reduction at the paper's two commands. Needs `make repro`'s outputs; writes
nothing. About 1 min per weight on 2 cores.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np
import polars as pl

from quad.columns import Q_COLUMNS, desired_state
from quad.compare.paired_runs import simulate
from quad.config import load_params
from quad.parallel import ExecutorSpec, run_tasks
from quad.study.optimise import optimise
from quad.study.validate import OPTIMISED, grid_reduction, per_node_reduction, validation_run
from quad.surrogate.ensemble import Ensemble


def _quiet(_line: str) -> None:
    pass


def validated(params, table: pl.DataFrame, seeds: int) -> pl.DataFrame:
    """The tuned Q of ``table`` at every grid node x seeds 0..seeds-1: rows like the validate stage's."""
    jobs = [validation_run(params, OPTIMISED, tuple(float(row[c]) for c in Q_COLUMNS), (row["node_vx"], row["node_vy"]),
                           seed_index=k) for row in table.iter_rows(named=True) for k in range(seeds)]
    out: dict[int, object] = {}
    run_tasks(simulate, jobs, ExecutorSpec(kind="local", workers=params.validate.workers), out.__setitem__)
    return pl.DataFrame([{"node_vx": o.run.command[0], "node_vy": o.run.command[1], "method": OPTIMISED,
                          "paper_node": False, "seed_index": o.run.seed_index, "fell": o.fell,
                          "e_composite": o.composite} for o in (out[i] for i in range(len(jobs)))])



def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--weights", type=float, nargs="+", default=[0.0, 0.25, 0.5, 1.0, 2.0, 4.0])
    ap.add_argument("--seeds", type=int, default=4)
    args = ap.parse_args()
    params = load_params(args.params)
    grid, ensemble = pl.read_parquet("data/grid.parquet"), Ensemble.load("data/ensemble")
    manual = (pl.read_parquet("data/validation/nodes.parquet")
              .filter((pl.col("method") == "manual") & ~pl.col("paper_node") & (pl.col("seed_index") < args.seeds))
              .select("node_vx", "node_vy", "method", "paper_node", "seed_index", "fell", "e_composite"))
    print("| weight | predicted composite | member std | grid reduction vs manual % [CI] | CI > 0 | CI < 0 "
          "| (0.7, 0) % | (0, 0.2) % | falls |\n|---:|---:|---:|---|---:|---:|---:|---:|---:|")
    results = []
    for w in args.weights:
        cfg = dataclasses.replace(params.optimise, uncertainty_weight=w)
        table, _ = optimise(params, grid, ensemble, cfg, log=_quiet)
        inputs = np.array([[*(row[c] for c in Q_COLUMNS), *desired_state(params, row["node_vx"], row["node_vy"])]
                           for row in table.iter_rows(named=True)])
        predicted, member_std = ensemble.predict_composite_stats(inputs)
        ours = validated(params, table, args.seeds)
        both = pl.concat([ours, manual])
        g = grid_reduction(both, OPTIMISED, "manual")
        node = per_node_reduction(both, OPTIMISED, "manual")
        at = {(round(r["node_vx"], 2), round(r["node_vy"], 2)): r["reduction_pct"] for r in node.iter_rows(named=True)}
        row = {"weight": w, "predicted": float(predicted.mean()), "member_std": float(member_std.mean()),
               **g, "paper_0.7_0": at.get((0.7, 0.0)), "paper_0_0.2": at.get((0.0, 0.2)),
               "falls": int(ours["fell"].sum())}
        results.append(row)
        print(f"| {w:g} | {row['predicted']:.4f} | {row['member_std']:.4f} | {g['mean_pct']:.2f} "
              f"[{g['lo_pct']:.2f}, {g['hi_pct']:.2f}] | {g['nodes_above']} | {g['nodes_below']} "
              f"| {row['paper_0.7_0']:.1f} | {row['paper_0_0.2']:.1f} | {row['falls']} |", flush=True)
    print(json.dumps(results))


if __name__ == "__main__":
    main()
