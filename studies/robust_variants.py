"""Robust tuning variants, each validated on the same paired seeds: the objective and the guard margins.

    .venv/bin/python studies/robust_variants.py [--model data/robust_model.npz] [--seeds 24]
        [--variant NAME=KEY:VALUE,KEY:VALUE ...]

Each variant is robust.tune of params.yaml with some fields replaced (default variants: the chance
constraint and the CVaR, each with the default guards; the chance constraint with a looser height
guard (0.3) and with none (10)). Every variant tunes its schedule through the robust surrogate
(quad.study.robust_tune), then all of them and the manual Q run robust_validate's fixed conditions
at its commands on --seeds paired seeds (quad.methods.robust_validate.runs_for). Printed per
variant: the falls over all conditions and the worst condition's, the mean composite reduction
against manual (two-stage CI over commands and seeds) at nominal and over all conditions, and the
height error at nominal against the manual Q's. This chose robust.tune.objective and the guard
margins (docs/robust.md, "Choosing the objective and the guards").
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np
import polars as pl

from quad.compare import stats
from quad.compare.paired_runs import run_all, table
from quad.config import load_params
from quad.methods.robust_validate import conditions, runs_for
from quad.parallel import executor_spec
from quad.store.q_table import QSchedule
from quad.study.robust_tune import robust_tune
from quad.surrogate.robust_model import RobustSurrogate, nominal_foot_friction

DEFAULT = ["chance=objective:chance", "cvar=objective:cvar", "chance_h0.3=objective:chance,height_margin:0.3",
           "chance_noguard=objective:chance,height_margin:10,norm_margin:100"]


def parse(spec: str) -> tuple[str, dict]:
    name, _, fields = spec.partition("=")
    out = {}
    for item in fields.split(","):
        key, _, value = item.partition(":")
        out[key] = value if key in ("objective", "yardstick") else float(value)
    return name, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--model", default="data/robust_model.npz")
    ap.add_argument("--seeds", type=int, default=24)
    ap.add_argument("--variant", nargs="*", default=DEFAULT)
    args = ap.parse_args()
    params = load_params(args.params)
    model = RobustSurrogate.load(args.model)
    mu = nominal_foot_friction(params)
    schedules = {}
    for name, fields in map(parse, args.variant):
        p = dataclasses.replace(params, robust=dataclasses.replace(
            params.robust, tune=dataclasses.replace(params.robust.tune, **fields)))
        tuned, metrics = robust_tune(p, model, mu, log=lambda line: None)
        schedules[name] = QSchedule(tuned)
        print(f"{name}: predicted reduction {metrics['pred_reduction_vs_manual_pct_mean']:+.1f} %, P(fall) "
              f"{metrics['pred_p_fall_mean']:.4f} (manual {metrics['manual_pred_p_fall_mean']:.4f}), constraint ok at "
              f"{metrics['nodes_constraint_ok']}, guards at {metrics['nodes_guards_ok']} of {metrics['nodes']}",
              file=sys.stderr)
    v = dataclasses.replace(params.robust.validate, seeds=args.seeds, baselines=("manual",))
    vp = dataclasses.replace(params, robust=dataclasses.replace(params.robust, validate=v))
    runs = table(run_all(runs_for(vp, schedules), executor_spec(params.collect, v.workers),
                         log=lambda line: print(line, file=sys.stderr), name="variants"))
    print("| variant | falls (all conditions) | worst condition | vs manual, nominal % [CI] | vs manual, all % [CI] "
          "| e_pz nominal (manual) |")
    print("|---|---|---|---|---|---|")
    manual_pz = float(runs.filter((pl.col("condition") == "nominal") & (pl.col("method") == "manual"))["e_pz"].mean())
    for name in [*schedules, "manual"]:
        mine = runs.filter(pl.col("method") == name)
        per = mine.group_by("condition").agg(pl.col("fell").sum()).sort("fell", descending=True)
        worst = f"{per['condition'][0]}: {per['fell'][0]}" if per["fell"][0] > 0 else "-"
        cells = [name, f"{int(mine['fell'].sum())}/{mine.height}", worst]
        for subset in (["nominal"], [c for c, _ in conditions(vp)]):
            if name == "manual":
                cells.append("-")
                continue
            rows = []
            for cond in subset:
                for (_vx, _vy), part in runs.filter(pl.col("condition") == cond).group_by(["vx", "vy"],
                                                                                          maintain_order=True):
                    m = part.filter(pl.col("method") == name).sort("seed_index")["e_composite"].to_numpy()
                    b = part.filter(pl.col("method") == "manual").sort("seed_index")["e_composite"].to_numpy()
                    rows.append(stats.reduction_pct(b, m))
            ci = stats.grid_ci(np.array(rows))
            cells.append(f"{ci.mean:+.1f} [{ci.lo:+.1f}, {ci.hi:+.1f}]")
        pz = float(mine.filter(pl.col("condition") == "nominal")["e_pz"].mean())
        cells.append(f"{pz:.3f} ({manual_pz:.3f})")
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
