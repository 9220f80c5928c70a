"""Schedules over (command, load) side by side, each against the fixed robust schedule and the first.

    .venv/bin/python studies/adaptive_tables.py NAME=TABLE[+mass] NAME=TABLE[+mass] ... [--seeds 48]

Every schedule runs on the online estimate, as deployed (``+mass``: with mpc.adapt_mass, the MPC's
mass following the estimate too), beside the fixed robust schedule (data/robust_q.parquet, alone and
with +mass), in adaptive_validate's runs: every level of adaptive.validate.payload_kg (on from the start,
at an offset drawn per seed) at each of its commands, and the payload step and removal under its
profile, on the same paired seeds. Per condition: each one's composite reduction against the robust
schedule and against the first schedule named, % [95 % CI over seeds and commands] (positive: better),
and the falls of each. Used for adaptive.tune.load_input (known against estimate) and for offsets
tuned with mpc.adapt_mass on (docs/adaptive.md).
"""

from __future__ import annotations

import argparse
import dataclasses

import polars as pl

from quad.compare.paired_runs import run_all, table
from quad.config import load_params
from quad.methods.adaptive_validate import MASS, REMOVED, STEP, Method, ci_text, load_runs, profile_runs, versus
from quad.parallel import executor_spec
from quad.store.load_q_table import LoadQSchedule
from quad.store.q_table import QSchedule

ROBUST = "robust"


def _method(arg: str) -> Method:
    name, sep, path = arg.partition("=")
    if not sep or not name or not path:
        raise SystemExit(f"adaptive_tables: {arg!r} is not NAME=TABLE[+mass]")
    mass = path.endswith(MASS)
    path = path.removesuffix(MASS)
    return Method(name + (MASS if mass else ""), load_schedule=LoadQSchedule.load(path), adapt_mass=mass)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tables", nargs="+", help="NAME=TABLE.parquet, +mass for mpc.adapt_mass on")
    ap.add_argument("--robust-q", default="data/robust_q.parquet")
    ap.add_argument("--seeds", type=int, default=48)
    ap.add_argument("--profile-seeds", type=int, default=48)
    args = ap.parse_args()
    params = load_params("params.yaml")
    v = dataclasses.replace(params.adaptive.validate, seeds=args.seeds, profile_seeds=args.profile_seeds)
    params = dataclasses.replace(params, adaptive=dataclasses.replace(params.adaptive, validate=v))
    robust = QSchedule.load(args.robust_q)
    schedules = [_method(arg) for arg in args.tables]
    every = [Method(ROBUST, schedule=robust), Method(ROBUST + MASS, schedule=robust, adapt_mass=True), *schedules]
    runs = load_runs(params, every) + profile_runs(params, every)
    frame = table(run_all(runs, executor_spec(params.collect, v.workers), log=lambda line: None))
    first = schedules[0].name
    print(f"{v.seeds} paired seeds x {len(v.commands_vx_mps)} commands per level, {v.duration_s:g} s; profiles: "
          f"{v.profile_seeds} seeds. Composite reduction % [95 % CI] against `{ROBUST}` (and against `{first}`), "
          "positive: better; falls.\n")
    others = [m.name for m in every if m.name != ROBUST]
    print("| condition | " + " | ".join(f"`{m}`" for m in others) + " | " +
          " | ".join(f"`{m.name}` vs `{first}`" for m in schedules[1:]) + " | falls " + "/".join(
              m.name for m in every) + " |")
    print("|---" * (1 + len(others) + len(schedules) - 1 + 1) + "|")
    conditions = [(f"{kg:g} kg", (pl.col("part") == "load") & (pl.col("payload_kg") == kg)) for kg in v.payload_kg]
    conditions += [(name, pl.col("part") == name) for name in (STEP, REMOVED)]
    for name, where in conditions:
        at = frame.filter(where)
        cells = [ci_text(versus(at, m, ROBUST)) for m in others] + [ci_text(versus(at, m.name, first))
                                                                  for m in schedules[1:]]
        falls = "/".join(str(int(at.filter(pl.col("method") == m.name)["fell"].sum())) for m in every)
        print(f"| {name} | " + " | ".join(cells) + f" | {falls} of {at.filter(pl.col('method') == ROBUST).height} |")


if __name__ == "__main__":
    main()
