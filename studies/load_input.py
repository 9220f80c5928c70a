"""Offsets tuned at the true load or on the online estimate (adaptive.tune.load_input), side by side.

    .venv/bin/python studies/load_input.py KNOWN_Q_PARQUET ESTIMATE_Q_PARQUET [--seeds 48] [--profile-seeds 48]

Both schedules over (command, load) run on the online estimate, as deployed, beside the fixed robust
schedule (data/robust_q.parquet), in adaptive_validate's runs: every level of adaptive.validate.payload_kg
(on from the start, at an offset drawn per seed) at each of its commands, and the payload step and
removal under its profile, on the same paired seeds. Per condition: each schedule's composite reduction
against the robust schedule, and the estimate-tuned one's against the known-tuned one, % [95 % CI over
seeds and commands] (positive: better), with the falls of each.
"""

from __future__ import annotations

import argparse
import dataclasses

import polars as pl

from quad.compare import stats
from quad.compare.paired_runs import reductions_by_command, run_all, table
from quad.config import load_params
from quad.methods.adaptive_validate import REMOVED, STEP, Method, load_runs, profile_runs
from quad.parallel import executor_spec
from quad.store.load_q_table import LoadQSchedule
from quad.store.q_table import QSchedule

ROBUST, KNOWN, ESTIMATE = "robust", "known", "estimate"


def _ci(at: pl.DataFrame, method: str, baseline: str) -> str:
    ci = stats.grid_ci(reductions_by_command(at, method, baseline))
    return f"{float(ci.mean):+.1f} [{float(ci.lo):+.1f}, {float(ci.hi):+.1f}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("known_q")
    ap.add_argument("estimate_q")
    ap.add_argument("--robust-q", default="data/robust_q.parquet")
    ap.add_argument("--seeds", type=int, default=48)
    ap.add_argument("--profile-seeds", type=int, default=48)
    args = ap.parse_args()
    params = load_params("params.yaml")
    v = dataclasses.replace(params.adaptive.validate, seeds=args.seeds, profile_seeds=args.profile_seeds)
    params = dataclasses.replace(params, adaptive=dataclasses.replace(params.adaptive, validate=v))
    every = [Method(ROBUST, schedule=QSchedule.load(args.robust_q)),
             Method(KNOWN, load_schedule=LoadQSchedule.load(args.known_q)),
             Method(ESTIMATE, load_schedule=LoadQSchedule.load(args.estimate_q))]
    runs = load_runs(params, every) + profile_runs(params, every)
    frame = table(run_all(runs, executor_spec(params.collect, v.workers), log=lambda line: None))
    print(f"{v.seeds} paired seeds x {len(v.commands_vx_mps)} commands per level, {v.duration_s:g} s; "
          f"profiles: {v.profile_seeds} seeds. Composite reduction % [95 % CI], positive: better.\n")
    print("| condition | known vs robust | estimate vs robust | estimate vs known | falls robust/known/estimate |")
    print("|---|---|---|---|---|")
    conditions = [(f"{kg:g} kg", (pl.col("part") == "load") & (pl.col("payload_kg") == kg)) for kg in v.payload_kg]
    conditions += [(name, pl.col("part") == name) for name in (STEP, REMOVED)]
    for name, where in conditions:
        at = frame.filter(where)
        falls = "/".join(str(int(at.filter(pl.col("method") == m)["fell"].sum())) for m in (ROBUST, KNOWN, ESTIMATE))
        print(f"| {name} | {_ci(at, KNOWN, ROBUST)} | {_ci(at, ESTIMATE, ROBUST)} | {_ci(at, ESTIMATE, KNOWN)} | "
              f"{falls} of {at.filter(pl.col('method') == ROBUST).height} |")


if __name__ == "__main__":
    main()
