"""The ceiling of per-command Q tuning at the paper's two commands: CMA-ES with a larger budget, validated.

    .venv/bin/python studies/cmaes_ceiling.py WORK_DIR [--budget 400]

Runs the baselines stage's CMA-ES (quad.methods.baselines.run_baselines, its seeds, population and
sigma) with --budget rollouts per node at the paper's two validation commands only (the nodes of
baselines.nodes_* replaced by the product of the two commands' vx and vy, so four nodes are tuned and
the two paper ones reported), into WORK_DIR (resumable; nothing under data/ is written). Then it
validates each tuned Q on the validate stage's own seeds and initial condition (validate.seeds
rollouts, quad.study.validate.validation_run) and pairs them seed by seed with the manual, refined and
231-rollout CMA-ES rows of data/validation/nodes.parquet (the paper-node rows). Prints, per command,
the mean reduction against manual with its 95 % paired bootstrap CI per method, and the refined
method's share of the ceiling (issue 16's target: at least 90 %). Needs `make repro`'s outputs.
About 2 min on 2 cores at --budget 400.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import polars as pl

from quad.columns import Q_COLUMNS
from quad.compare import stats
from quad.compare.paired_runs import simulate
from quad.config import load_params
from quad.methods.baselines import run_baselines
from quad.parallel import ExecutorSpec, run_tasks
from quad.study.validate import paper_node_commands, validation_run

COMPARED = ("cmaes", "refined", "optimised")
"""Methods of the committed validation shown beside the ceiling."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("work_dir")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--budget", type=int, default=400)
    args = ap.parse_args()
    params = load_params(args.params)
    commands = paper_node_commands(params)
    b = dataclasses.replace(params.baselines, tuners=("cmaes",), budget=args.budget,
                            nodes_vx_mps=tuple(sorted({c[0] for c in commands})),
                            nodes_vy_mps=tuple(sorted({c[1] for c in commands})))
    tuned_params = dataclasses.replace(params, baselines=b)
    table, _ = run_baselines(tuned_params, pl.read_parquet("data/grid.parquet"), Path(args.work_dir),
                             log=lambda line: print(line, flush=True))
    committed = pl.read_parquet("data/validation/nodes.parquet").filter(pl.col("paper_node"))
    seeds = params.validate.seeds
    jobs = []
    for command in commands:
        row = table.filter((pl.col("node_vx") == command[0]) & (pl.col("node_vy") == command[1])).row(0, named=True)
        q = tuple(float(row[c]) for c in Q_COLUMNS)
        jobs.extend(validation_run(params, f"cmaes_{args.budget}", q, command, paper_node=True, seed_index=k)
                    for k in range(seeds))
    out: dict[int, object] = {}
    run_tasks(simulate, jobs, ExecutorSpec(kind="local", workers=params.validate.workers), out.__setitem__)
    ceiling = {}
    for o in out.values():
        ceiling.setdefault(o.run.command, {})[o.run.seed_index] = o.composite
    print("\n| command | method | rollouts a node | composite | reduction vs manual % [95 % CI] |\n"
          "|---|---|---:|---:|---|")
    for command in commands:
        at = committed.filter((pl.col("node_vx") == command[0]) & (pl.col("node_vy") == command[1]))
        manual = at.filter(pl.col("method") == "manual").sort("seed_index")["e_composite"].to_numpy()
        rows = {f"cmaes_{args.budget}": np.array([ceiling[command][k] for k in range(seeds)])}
        rows.update({m: at.filter(pl.col("method") == m).sort("seed_index")["e_composite"].to_numpy()
                     for m in COMPARED})
        means = {}
        for method, c in rows.items():
            if c.size != manual.size:
                continue
            ci = stats.node_ci(stats.reduction_pct(manual[None, :], c[None, :]))
            means[method] = float(ci.mean[0])
            used = args.budget if method.startswith("cmaes_") else ""
            print(f"| ({command[0]:g}, {command[1]:g}) | {method} | {used} | {c.mean():.3f} "
                  f"| {ci.mean[0]:+.1f} [{ci.lo[0]:+.1f}, {ci.hi[0]:+.1f}] |")
        top = means[f"cmaes_{args.budget}"]
        if "refined" in means and top > 0:
            share = 100 * means["refined"] / top
            print(f"| ({command[0]:g}, {command[1]:g}) | refined / ceiling | | | {share:.0f} % |")


if __name__ == "__main__":
    main()
