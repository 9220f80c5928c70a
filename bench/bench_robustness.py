"""Cost of the `robustness` stage at the params' defaults: projected from a sample, or measured.

    .venv/bin/python bench/bench_robustness.py [--params params.yaml] [--optimised data/optimised_q.parquet]
                                               [--sample 8] [--full]

Builds the stage's runs (quad.methods.robustness.runs_for), simulates ``--sample`` of them spread
over kinds, levels, commands and methods on the stage's executor, and prints the projected wall
time of all of them (sample wall time x runs / sample); ``--full`` runs the whole set and prints
the actual time beside the projection (target: <= 10 min on the project's 2-core machine). Without
an optimised table (before `optimise` has run) the reference Q stands in for the schedule: the
cost of a rollout does not depend on which Q it runs much. The schedule also stands in for each
method of robustness.schedules (refined, tuners): the same number of runs as the stage.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import polars as pl

from quad.columns import Q_COLUMNS
from quad.compare.paired_runs import OPTIMISED, run_all, simulate
from quad.config import load_params, q_from_set
from quad.methods.robustness import runs_for
from quad.parallel import executor_spec, local_workers
from quad.store.q_table import QSchedule


def schedule_or_stand_in(params, path: str) -> QSchedule:
    if Path(path).exists():
        return QSchedule.load(path)
    q = dict(zip(Q_COLUMNS, q_from_set(params, "reference"), strict=True))
    return QSchedule(pl.DataFrame([{"node_vx": vx, "node_vy": vy, **q} for vx in (-1.0, 1.0) for vy in (-1.0, 1.0)]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--optimised", default="data/optimised_q.parquet")
    ap.add_argument("--sample", type=int, default=8)
    ap.add_argument("--full", action="store_true")
    args = ap.parse_args()
    params = load_params(args.params)
    schedule = schedule_or_stand_in(params, args.optimised)
    runs = runs_for(params, {name: schedule for name in (OPTIMISED, *params.robustness.schedules)})
    workers = min(local_workers(params.robustness.workers), len(runs))
    spec = executor_spec(params.collect, workers)          # the stage's executor
    pick = np.linspace(0, len(runs) - 1, min(args.sample, len(runs))).round().astype(int)
    simulate(runs[0])              # compile in this process: the forked workers inherit it (as in the stage, once)
    start = time.perf_counter()
    sample = run_all([runs[i] for i in pick], spec, log=lambda _: None)
    sample_s = time.perf_counter() - start
    projected = sample_s * len(runs) / len(pick)
    r = params.robustness
    print(f"robustness: {len(runs)} rollouts of {r.duration_s:g} s ({len(runs) // r.seeds} groups x {r.seeds} seeds), "
          f"{workers} workers")
    print(f"  sample of {len(pick)}: {sample_s:.1f} s wall ({np.mean([o.wall_s for o in sample]):.2f} s per rollout "
          f"in a worker); projected total {projected:.0f} s = {projected / 60:.1f} min (target <= 10 min)")
    if args.full:
        start = time.perf_counter()
        run_all(runs, spec, log=lambda _: None)
        actual = time.perf_counter() - start
        print(f"  full run: {actual:.0f} s = {actual / 60:.1f} min (projection {projected / actual:.2f} x actual)")


if __name__ == "__main__":
    main()
