"""How much a Q can gain while it holds the height: CMA-ES in simulation, per height margin.

    .venv/bin/python studies/height_front.py [--margins 0.1,0.5,1,inf] [--generations 25] [--seeds 16]
        [--train-on nominal|conditions|CONDITION] [--start reference|manual|optimised|refined|robust]

The robust study's target at nominal (15 % better than manual at (0.7, 0), 10 % at (0, 0.2)) and its
height guard (e_pz within robust.tune.height_margin of the manual Q's) pull against each other: every
tuned Q of the nominal study that gains 15 % or more walks low (reports/validation.md). This asks the
simulator, not a surrogate, what the guard costs. At each of robust.validate's commands and for each
margin, CMA-ES (the ``cmaes`` package) on ln Q within optimise.q_range, started at --start's Q set
with step --sigma, minimises

    mean_j c_j(Q) / c_j(manual) + falls / rollouts
        + 1000 relu(mean_nominal e_pz(Q) / mean_nominal e_pz(manual) - (1 + margin))^2

over --train-seeds rollouts of robust.validate.duration_s per training condition (the same seeds for
every candidate: common random numbers; a fall's composite is its held error, as everywhere): with
``--train-on nominal`` the nominal condition only, with ``conditions`` every condition of stage
robust_validate (quad.methods.robust_validate.conditions; a ceiling of what the robust study can
reach at these commands, tuned on its own conditions, but on seeds apart from its validation's), or
one of them by name (``"payload 10 kg"``: what a Q for a known load could gain). The height term
reads the nominal rollouts, or all of them where none is nominal. ``--objective worst`` replaces the
first mean by the largest of the training conditions' means (a Q better than manual in every
condition, if one exists). --start: a Q set of params.yaml, or a schedule of the study at the
command (``optimised``, ``refined``, ``robust``, ``robust_refined``: data/NAME_q.parquet).
All margins and commands step in lockstep, one generation of all of them per parallel batch. The
best candidate told is then validated with the manual and the reference Q on --seeds fresh paired
seeds (robust_validate's) under robust_validate's conditions, and the script prints per command
and condition the reduction against manual [95 % CI], e_pz and falls, then the reductions against
the robust schedule (data/robust_q.parquet) where it exists. Writes nothing; --train-on
nominal about 6 min on 2 cores at the defaults, conditions about 12 times the tuning part.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import cmaes
import numpy as np
import polars as pl

from quad.compare import stats
from quad.compare.paired_runs import Run, run_all, seed_of, table, with_noise
from quad.config import load_params, q_from_set
from quad.methods.robust_validate import commands, conditions, payload_offset_B_m
from quad.parallel import executor_spec
from quad.sim.disturbance import with_disturbance
from quad.store.q_table import QSchedule

PENALTY = 1000.0
SCHEDULES = ("optimised", "refined", "robust", "robust_refined")
"""Schedules --start may name: data/NAME_q.parquet."""
TRAIN_SEED = 9001
"""Seed base of the tuning rollouts, apart from robust.validate.seed's (the validation's)."""


def condition_runs(params, command, qs: dict[str, np.ndarray], seeds: int, which: list[tuple[str, dict]],
                   seed_base: int, index_base: int) -> list[Run]:
    """Every (condition, seed, Q) run at one command. Seed j simulates with seed_of(seed_base, j) and
    carries the payload offset of robust_validate's seed index_base + j, the same for every Q
    (seed_base robust.validate.seed and index_base 0: robust_validate's own seeds)."""
    base = with_noise(params, params.robust.validate.initial_joint_noise_rad)
    runs = []
    for name, fields in which:
        for j in range(seeds):
            offset = payload_offset_B_m(params, index_base + j) if fields.get("payload_kg", 0) > 0 else (0.0, 0.0, 0.0)
            disturbed = with_disturbance(base, **fields, payload_offset_B_m=offset)
            runs += [Run(params=disturbed, method=k, seed_index=j, seed=seed_of(seed_base, j),
                         duration_s=params.robust.validate.duration_s, command=command, q=tuple(float(x) for x in q),
                         labels=(("condition", name), ("vx", command[0]), ("vy", command[1]))) for k, q in qs.items()]
    return runs


def value(frame: pl.DataFrame, manual: pl.DataFrame, margin: float, worst: bool = False) -> float:
    """The objective of the module docstring for one candidate's rows (paired with manual's by condition
    and seed); worst: the largest of the conditions' mean ratios instead of the mean over all rows."""
    key = ["condition", "seed_index"]
    ratio = frame.sort(key)["e_composite"].to_numpy() / manual.sort(key)["e_composite"].to_numpy()
    by_condition = pl.DataFrame({"condition": frame.sort(key)["condition"], "ratio": ratio})
    c = by_condition.group_by("condition").agg(pl.col("ratio").mean())["ratio"].max() if worst else ratio.mean()
    rows = pl.col("condition") == "nominal" if (frame["condition"] == "nominal").any() else pl.lit(True)
    height = frame.filter(rows)["e_pz"].mean() / manual.filter(rows)["e_pz"].mean()
    over = max(0.0, height - (1.0 + margin)) if math.isfinite(margin) else 0.0
    return float(c + frame["fell"].mean() + PENALTY * over ** 2)


def start_log_q(params, name: str, command: tuple[float, float]) -> np.ndarray:
    """ln Q (12,) of a Q set, or of a schedule of the study at the command."""
    if name in SCHEDULES:
        return np.log(QSchedule.load(f"data/{name}_q.parquet")(np.array(command)))
    return np.log(q_from_set(params, name))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--margins", default="0.1,0.5,1,inf")
    ap.add_argument("--generations", type=int, default=25)
    ap.add_argument("--population", type=int, default=12)
    ap.add_argument("--sigma", type=float, default=0.5)
    ap.add_argument("--train-seeds", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--start", default="reference")
    ap.add_argument("--train-on", default="nominal", help="nominal, conditions or one condition's name")
    ap.add_argument("--objective", choices=("mean", "worst"), default="mean",
                    help="over the training conditions: the mean ratio, or the worst condition's")
    args = ap.parse_args()
    params = load_params("params.yaml")
    spec = executor_spec(params.collect, 0)
    quiet = lambda line: None  # noqa: E731
    margins = [float(m) for m in args.margins.split(",")]
    lo, hi = (math.log(v) for v in params.optimise.q_range)
    manual_q = q_from_set(params, "manual")
    cmds = commands(params)
    named = dict(conditions(params))
    if args.train_on == "conditions":
        which = conditions(params)
    elif args.train_on in named:
        which = [(args.train_on, named[args.train_on])]
    else:
        raise SystemExit(f"--train-on: {args.train_on!r} is not nominal, conditions or one of {', '.join(named)}")
    train = lambda c, qs: condition_runs(params, c, qs, args.train_seeds, which, TRAIN_SEED, TRAIN_SEED)  # noqa: E731
    manual = {c: table(run_all(train(c, {"manual": manual_q}), spec, log=quiet)) for c in cmds}
    start = {c: np.clip(start_log_q(params, args.start, c), lo, hi) for c in cmds}
    cma = {(c, m): cmaes.CMA(mean=start[c].copy(), sigma=args.sigma, bounds=np.tile([lo, hi], (12, 1)),
                             seed=0, population_size=args.population) for c in cmds for m in margins}
    best = {(c, m): (math.inf, start[c].copy()) for c, m in cma}
    for g in range(args.generations):
        asked = {key: [opt.ask() for _ in range(opt.population_size)] for key, opt in cma.items()}
        runs = []
        for (c, m), xs in asked.items():
            runs += train(c, {f"{m}|{i}": np.exp(x) for i, x in enumerate(xs)})
        frame = table(run_all(runs, spec, log=quiet))
        for (c, m), xs in asked.items():
            at = frame.filter((pl.col("vx") == c[0]) & (pl.col("vy") == c[1]))
            values = [value(at.filter(pl.col("method") == f"{m}|{i}"), manual[c], m,
                            args.objective == "worst") for i in range(len(xs))]
            cma[(c, m)].tell(list(zip(xs, values, strict=True)))
            i = int(np.argmin(values))
            if values[i] < best[(c, m)][0]:
                best[(c, m)] = (values[i], xs[i].copy())
        print(f"generation {g + 1}/{args.generations}: " + ", ".join(
            f"{c} m={m:g}: {best[(c, m)][0]:.3f}" for c, m in cma), file=sys.stderr, flush=True)
    validate(params, spec, args, cmds, margins, best, manual_q)


def validate(params, spec, args, cmds, margins, best, manual_q) -> None:
    runs = []
    for c in cmds:
        qs = {"manual": manual_q, "reference": q_from_set(params, "reference")}
        if Path("data/robust_q.parquet").exists():
            qs["robust"] = QSchedule.load("data/robust_q.parquet")(np.array(c))
        qs.update({f"margin {m:g}": np.exp(best[(c, m)][1]) for m in margins})
        runs += condition_runs(params, c, qs, args.seeds, conditions(params), params.robust.validate.seed, 0)
    frame = table(run_all(runs, spec, log=lambda line: print(line, file=sys.stderr), name="height_front"))
    methods = [m for m in frame["method"].unique(maintain_order=True) if m != "manual"]
    for against in ("manual", "robust"):
        if against not in frame["method"]:
            continue
        for c in cmds:
            print(f"\n### ({c[0]:g}, {c[1]:g}) m/s: reduction against {against} % [95 % CI], e_pz ({against}'s), falls")
            shown = [m for m in methods if m != against]
            print("| condition | " + " | ".join(shown) + " |")
            print("|---|" + "---|" * len(shown))
            at_c = frame.filter((pl.col("vx") == c[0]) & (pl.col("vy") == c[1]))
            for name, _ in conditions(params):
                at = at_c.filter(pl.col("condition") == name)
                base = at.filter(pl.col("method") == against).sort("seed_index")
                cells = []
                for method in shown:
                    mine = at.filter(pl.col("method") == method).sort("seed_index")
                    red = stats.node_ci(stats.reduction_pct(base["e_composite"].to_numpy(),
                                                            mine["e_composite"].to_numpy()))
                    cells.append(f"{red.mean[0]:+.1f} [{red.lo[0]:+.1f}, {red.hi[0]:+.1f}], "
                                 f"{mine['e_pz'].mean():.3f} ({base['e_pz'].mean():.3f}), {int(mine['fell'].sum())}")
                print(f"| {name} | " + " | ".join(cells) + " |")
    print("\nQ found (eq. 6 order), per command and margin:")
    for (c, m), (val, x) in best.items():
        print(f"{c} margin {m:g}: objective {val:.3f}, Q = [" + ", ".join(f"{q:.3g}" for q in np.exp(x)) + "]")


if __name__ == "__main__":
    main()
