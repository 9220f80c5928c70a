"""Where robust_tune starts, and how far it goes: the robust schedule from the manual or the reference Q.

    .venv/bin/python studies/robust_start.py [--seeds 16]

Tunes four variants through the robust surrogate (data/robust_model.npz, robust_tune's): from the
manual Q with 300 Adam steps (the first paper-scale run's setting), and from the reference Q with
CVaR and 300 or 100 steps or with the chance constraint, then runs each with the manual and the
reference Q under robust_validate's conditions on --seeds paired seeds (its first ones) and prints
robust_validate's verdict table. What robust.tune.initial_q_set and iterations were chosen by
(docs/robust.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

from quad.compare.paired_runs import run_all, table
from quad.config import load_params
from quad.methods.robust_validate import runs_for, verdict, verdict_table
from quad.parallel import executor_spec
from quad.store.q_table import QSchedule
from quad.study.robust_tune import robust_tune
from quad.surrogate.robust_model import RobustSurrogate, nominal_foot_friction

VARIANTS = {"manual_cvar_300": ("manual", "cvar", 300), "reference_cvar_300": ("reference", "cvar", 300),
            "reference_cvar_100": ("reference", "cvar", 100), "reference_chance_300": ("reference", "chance", 300)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=16)
    args = ap.parse_args()
    params = load_params("params.yaml")
    friction = nominal_foot_friction(params)
    schedules = {}
    for name, (start, objective, iterations) in VARIANTS.items():
        tune = dataclasses.replace(params.robust.tune, initial_q_set=start, objective=objective, iterations=iterations)
        variant = dataclasses.replace(params, robust=dataclasses.replace(params.robust, tune=tune))
        q, _ = robust_tune(variant, RobustSurrogate.load("data/robust_model.npz"), friction, log=lambda line: None)
        schedules[name] = QSchedule(q.select("node_vx", "node_vy", *[c for c in q.columns if c.startswith("q_")]))
    v = dataclasses.replace(params.robust.validate, seeds=args.seeds, baselines=("manual", "reference"))
    params = dataclasses.replace(params, robust=dataclasses.replace(params.robust, validate=v))
    runs = table(run_all(runs_for(params, schedules), executor_spec(params.collect, 0),
                         log=lambda line: print(line, file=sys.stderr), name="robust_start"))
    print(verdict_table(verdict(params, runs, list(schedules))))


if __name__ == "__main__":
    main()
