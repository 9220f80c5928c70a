"""Does a load adaptation tuned by the simulator transfer across commands? One log-Q offset per load level.

    .venv/bin/python studies/load_offset.py [--loads 5,10] [--generations 15] [--seeds 16]

The law: Q(v, L) = Q_robust(v) * exp(delta_L), the fixed robust schedule (data/robust_q.parquet) times
one offset per load level (12 numbers, the same at every command; delta_0 = 0, so the unloaded robot
runs the robust schedule itself). At each level L, CMA-ES (start 0, step --sigma) tunes delta_L in
simulation on --train-seeds rollouts at each of the --commands (away from robust_validate's two
commands, which are kept for validation), every rollout carrying L at an offset drawn per seed,
minimising the mean composite ratio to the robust schedule's on the same seeds, plus the fall rate,
plus height_front's height penalty against the manual Q's e_pz at L (margin --margin). Then the
robust schedule and the law run on robust_validate's first --seeds seeds at its two commands, each
tuned level and each midpoint between two levels (delta interpolated linearly, as LoadQSchedule
interpolates log Q), and the script prints the reduction against the robust schedule [95 % CI],
e_pz and falls. Writes nothing.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys

import cmaes
import numpy as np
import polars as pl
from height_front import TRAIN_SEED, condition_runs, value

from quad.compare import stats
from quad.compare.paired_runs import run_all, table
from quad.config import load_params, q_from_set
from quad.methods.robust_validate import commands
from quad.parallel import executor_spec
from quad.store.q_table import QSchedule

ROBUST = "data/robust_q.parquet"


def payload(kg: float) -> list[tuple[str, dict]]:
    return [(f"payload {kg:g} kg", {"payload_kg": kg})]


def add_offset_tuning_args(ap: argparse.ArgumentParser, *, generations: int) -> None:
    """The arguments of a CMA-ES offset over the robust schedule tuned in simulation (this study's and
    robust_offset.py's): training commands, CMA-ES's size and step, seeds, height margin."""
    ap.add_argument("--commands", default="0.4:0,-0.4:0.1,0:-0.3,0.55:-0.15", help="vx:vy,... tuned at")
    ap.add_argument("--generations", type=int, default=generations)
    ap.add_argument("--population", type=int, default=10)
    ap.add_argument("--sigma", type=float, default=0.3)
    ap.add_argument("--train-seeds", type=int, default=2)
    ap.add_argument("--margin", type=float, default=0.1)
    ap.add_argument("--seeds", type=int, default=16)


def training_commands(text: str) -> list[tuple[float, ...]]:
    """--commands "vx:vy,vx:vy" as [(vx, vy), ...]."""
    return [tuple(float(v) for v in c.split(":")) for c in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loads", default="5,10")
    add_offset_tuning_args(ap, generations=15)
    args = ap.parse_args()
    params = load_params("params.yaml")
    spec = executor_spec(params.collect, 0)
    quiet = lambda line: None  # noqa: E731
    robust = QSchedule.load(ROBUST)
    loads = [float(x) for x in args.loads.split(",")]
    train_cmds = training_commands(args.commands)
    manual_q = q_from_set(params, "manual")

    def runs_at(load, qs_of_command, seeds, cmds, seed_base, index_base):
        return [r for c in cmds for r in condition_runs(params, c, qs_of_command(c), seeds, payload(load), seed_base,
                                                        index_base)]

    def baseline(load):
        qs = lambda c: {"robust": robust(np.array(c)), "manual": manual_q}  # noqa: E731
        return table(run_all(runs_at(load, qs, args.train_seeds, train_cmds, TRAIN_SEED, TRAIN_SEED), spec, log=quiet))

    base = {load: baseline(load) for load in loads}
    cma = {load: cmaes.CMA(mean=np.zeros(12), sigma=args.sigma, seed=0, population_size=args.population)
           for load in loads}
    best = {load: (math.inf, np.zeros(12)) for load in loads}
    for g in range(args.generations):
        asked = {load: [opt.ask() for _ in range(opt.population_size)] for load, opt in cma.items()}
        runs = []
        for load, xs in asked.items():
            qs = lambda c, xs=xs: {f"{i}": robust(np.array(c)) * np.exp(x) for i, x in enumerate(xs)}  # noqa: E731
            runs += runs_at(load, qs, args.train_seeds, train_cmds, TRAIN_SEED, TRAIN_SEED)
        frame = table(run_all(runs, spec, log=quiet))
        for load, xs in asked.items():
            at = frame.filter(pl.col("condition") == payload(load)[0][0])
            b = base[load]
            values = []
            for i in range(len(xs)):
                mine = at.filter(pl.col("method") == f"{i}")
                # the ratio to the robust schedule, the height against manual's: value() pairs rows by
                # (condition, seed), so the commands go into the key through the condition label
                ratio = value(by_command(mine), by_command(b.filter(pl.col("method") == "robust")), math.inf)
                height = mine["e_pz"].mean() / b.filter(pl.col("method") == "manual")["e_pz"].mean()
                values.append(ratio + 1000.0 * max(0.0, height - 1.0 - args.margin) ** 2)
            cma[load].tell(list(zip(xs, values, strict=True)))
            i = int(np.argmin(values))
            if values[i] < best[load][0]:
                best[load] = (values[i], xs[i].copy())
        print(f"generation {g + 1}/{args.generations}: " + ", ".join(f"{load:g} kg: {best[load][0]:.3f}"
                                                                      for load in loads), file=sys.stderr, flush=True)
    validate(params, spec, args, robust, loads, best, quiet)


def by_command(frame: pl.DataFrame) -> pl.DataFrame:
    """The rows with the command folded into the condition label (value() pairs by condition and seed)."""
    return frame.with_columns((pl.col("condition") + pl.col("vx").cast(str) + "," + pl.col("vy").cast(str))
                              .alias("condition"))


def validate(params, spec, args, robust, loads, best, quiet) -> None:
    deltas = {load: best[load][1] for load in loads}
    levels = [0.0, *loads]
    deltas[0.0] = np.zeros(12)
    shown = sorted({*loads, *[(a + b) / 2 for a, b in itertools.pairwise(levels)]})

    def delta_at(load):
        lo = max(level for level in levels if level <= load)
        hi = min(level for level in levels if level >= load)
        w = 0.0 if hi == lo else (load - lo) / (hi - lo)
        return (1 - w) * deltas[lo] + w * deltas[hi]

    runs = []
    for load in shown:
        qs = lambda c, load=load: {"robust": robust(np.array(c)),  # noqa: E731
                                   "law": robust(np.array(c)) * np.exp(delta_at(load))}
        runs += [r for c in commands(params)
                 for r in condition_runs(params, c, qs(c), args.seeds, payload(load), params.robust.validate.seed, 0)]
    frame = table(run_all(runs, spec, log=lambda line: print(line, file=sys.stderr), name="load_offset"))
    print("| payload | command | law vs robust % [95 % CI] | e_pz law (robust) | falls law/robust |")
    print("|---|---|---|---|---|")
    for load in shown:
        for c in commands(params):
            at = frame.filter((pl.col("condition") == payload(load)[0][0]) & (pl.col("vx") == c[0])
                              & (pl.col("vy") == c[1]))
            r = at.filter(pl.col("method") == "robust").sort("seed_index")
            m = at.filter(pl.col("method") == "law").sort("seed_index")
            red = stats.node_ci(stats.reduction_pct(r["e_composite"].to_numpy(), m["e_composite"].to_numpy()))
            print(f"| {load:g} kg{'' if load in loads else ' (interpolated)'} | ({c[0]:g}, {c[1]:g}) | "
                  f"{red.mean[0]:+.1f} [{red.lo[0]:+.1f}, {red.hi[0]:+.1f}] | {m['e_pz'].mean():.3f} "
                  f"({r['e_pz'].mean():.3f}) | {int(m['fell'].sum())}/{int(r['fell'].sum())} |")
    for load in loads:
        print(f"delta at {load:g} kg (objective {best[load][0]:.3f}): Q factor = ["
              + ", ".join(f"{v:.3g}" for v in np.exp(deltas[load])) + "]")


if __name__ == "__main__":
    main()
