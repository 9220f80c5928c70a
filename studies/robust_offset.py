"""One log-Q offset over the robust schedule, tuned by the simulator under every disturbance condition.

    .venv/bin/python studies/robust_offset.py [--objective worst|mean] [--generations 20] [--train-seeds 2]
        [--seeds 16] [--margin 0.1]

Q(v) = Q_robust(v) * exp(delta): the robust schedule (data/robust_q.parquet) times one offset (12
numbers, the same at every command). CMA-ES (start 0, step --sigma, --population candidates) tunes
delta in simulation at the --commands (away from robust_validate's two, which are kept for the
validation), on --train-seeds rollouts per command and condition of robust_validate
(quad.methods.robust_validate.conditions; seeds apart from its validation's, the same for every
candidate), minimising height_front's value against the manual Q on the same rollouts: the worst
condition's mean composite ratio (--objective worst) or the mean over all rows (mean), plus the fall
rate, plus the height penalty at nominal (margin --margin, robust.tune.height_margin's default). Then
the robust schedule, the offset one and the manual Q run on robust_validate's first --seeds seeds at
its two commands under every condition, and the script prints per command and condition each one's
reduction against manual [95 % CI] with falls, and the offset schedule's against the robust one.
Writes nothing. This asks whether the surrogate's miss of "better than manual in every condition"
(docs/robust.md, "What one Q can reach") can be closed by a few numbers tuned in simulation. The
answer made it a stage: `robust_offset` (quad.study.robust_offset, params robust.offset) runs the same
search in the pipeline on its own seeds, and robust_validate validates its schedule.
"""

from __future__ import annotations

import argparse
import math
import sys

import cmaes
import numpy as np
import polars as pl
from height_front import TRAIN_SEED, condition_runs, value
from load_offset import add_offset_tuning_args, by_command, training_commands

from quad.compare import stats
from quad.compare.paired_runs import run_all, table
from quad.config import load_params, q_from_set
from quad.methods.robust_validate import commands, conditions
from quad.parallel import executor_spec
from quad.store.q_table import QSchedule

ROBUST = "data/robust_q.parquet"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objective", choices=("worst", "mean"), default="worst")
    add_offset_tuning_args(ap, generations=20)
    args = ap.parse_args()
    params = load_params("params.yaml")
    spec = executor_spec(params.collect, 0)
    quiet = lambda line: None  # noqa: E731
    robust = QSchedule.load(ROBUST)
    manual_q = q_from_set(params, "manual")
    train_cmds = training_commands(args.commands)
    every = conditions(params)

    def train(qs_of_command):
        return [r for c in train_cmds
                for r in condition_runs(params, c, qs_of_command(c), args.train_seeds, every, TRAIN_SEED, TRAIN_SEED)]

    manual = by_command(table(run_all(train(lambda c: {"manual": manual_q}), spec, log=quiet)))
    opt = cmaes.CMA(mean=np.zeros(12), sigma=args.sigma, seed=0, population_size=args.population)
    best = (math.inf, np.zeros(12))
    for g in range(args.generations):
        xs = [opt.ask() for _ in range(opt.population_size)]
        frame = by_command(table(run_all(train(
            lambda c, xs=xs: {str(i): robust(np.array(c)) * np.exp(x) for i, x in enumerate(xs)}), spec, log=quiet)))
        values = [value(frame.filter(pl.col("method") == str(i)), manual, args.margin, args.objective == "worst")
                  for i in range(len(xs))]
        opt.tell(list(zip(xs, values, strict=True)))
        i = int(np.argmin(values))
        if values[i] < best[0]:
            best = (values[i], xs[i].copy())
        print(f"generation {g + 1}/{args.generations}: best {best[0]:.4f}", file=sys.stderr, flush=True)
    validate(params, spec, args, robust, manual_q, best)


def validate(params, spec, args, robust, manual_q, best) -> None:
    runs = []
    for c in commands(params):
        qs = {"manual": manual_q, "robust": robust(np.array(c)), "offset": robust(np.array(c)) * np.exp(best[1])}
        runs += condition_runs(params, c, qs, args.seeds, conditions(params), params.robust.validate.seed, 0)
    frame = table(run_all(runs, spec, log=lambda line: print(line, file=sys.stderr), name="robust_offset"))
    for c in commands(params):
        print(f"\n### ({c[0]:g}, {c[1]:g}) m/s, {args.seeds} seeds: reduction % [95 % CI], falls")
        print("| condition | robust vs manual | offset vs manual | offset vs robust | e_pz offset (manual) |")
        print("|---|---|---|---|---|")
        at_c = frame.filter((pl.col("vx") == c[0]) & (pl.col("vy") == c[1]))
        for name, _ in conditions(params):
            at = at_c.filter(pl.col("condition") == name)
            rows = {m: at.filter(pl.col("method") == m).sort("seed_index") for m in ("manual", "robust", "offset")}
            cells = []
            for method, against in (("robust", "manual"), ("offset", "manual"), ("offset", "robust")):
                red = stats.node_ci(stats.reduction_pct(rows[against]["e_composite"].to_numpy(),
                                                        rows[method]["e_composite"].to_numpy()))
                cells.append(f"{red.mean[0]:+.1f} [{red.lo[0]:+.1f}, {red.hi[0]:+.1f}], "
                             f"{int(rows[method]['fell'].sum())}")
            print(f"| {name} | " + " | ".join(cells) + f" | {rows['offset']['e_pz'].mean():.3f} "
                  f"({rows['manual']['e_pz'].mean():.3f}) |")
    print(f"\noffset (objective {best[0]:.4f}): Q factor = [" + ", ".join(f"{v:.3g}" for v in np.exp(best[1])) + "]")


if __name__ == "__main__":
    main()
