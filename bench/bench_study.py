"""Cost of the study's baselines + validate stages at params.yaml's defaults, projected from a small sample.

    .venv/bin/python bench/bench_study.py [--rollouts 6] [--bo-trials 60]

Measures, in this run: the wall time of one validation rollout (validate.duration_s, at the paper's
nodes, one process), each tuner's own ask/tell overhead per evaluation (a synthetic objective, so
no rollouts), BO's over a run of --bo-trials trials (its GP fit grows with the trials: a power law
fitted to the later trials extrapolates it to the budget). Then counts the rollouts both stages
simulate at the defaults and projects their wall time on baselines.workers / validate.workers
processes (parallel efficiency 1.94 of 2, bench_collect's), BO's overhead added in full (it runs
in the driver). Timings on a loaded machine are noisy; the counts are exact.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import polars as pl

from quad.columns import Q_COLUMNS
from quad.compare.paired_runs import simulate
from quad.config import load_params, q_from_set
from quad.methods.baselines import nodes_for
from quad.methods.tuners import make_tuner
from quad.parallel import local_workers
from quad.study.grid import node_axes
from quad.study.validate import jobs_for, paper_node_commands, validation_run

EFFICIENCY_2 = 1.94 / 2


def tuner_overhead(params, name: str, trials: int) -> list[float]:
    """Seconds of ask + tell per evaluation of one tuner, over `trials` evaluations (synthetic objective)."""
    b = params.baselines
    t = make_tuner(name, budget=trials, q_range=b.q_range, seed=0, batch=b.batch, population=b.cmaes_population,
                   sigma=b.cmaes_sigma, startup=b.bo_startup_trials)
    out = []
    while t.remaining > 0:
        start = time.perf_counter()
        x = t.ask()
        t.tell(x, np.sum((x - 1.0) ** 2, axis=1))
        out += [(time.perf_counter() - start) / len(x)] * len(x)
    return out


def bo_total(per_trial: list[float], budget: int, startup: int) -> float:
    """BO overhead of one node's whole budget: measured trials, then a power law a n^b of the later ones."""
    n = np.arange(1, len(per_trial) + 1)
    later = n > max(startup, len(per_trial) // 2)
    b, log_a = np.polyfit(np.log(n[later]), np.log(np.maximum(per_trial, 1e-6))[later], 1)
    rest = np.arange(len(per_trial) + 1, budget + 1)
    return float(np.sum(per_trial[:budget]) + np.sum(np.exp(log_a) * rest ** b))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--rollouts", type=int, default=6)
    ap.add_argument("--bo-trials", type=int, default=60)
    ap.add_argument("--collect-run-json", default="reports/collect_run.json",
                    help="the collect stage's measurements of its run (wall time, rollouts per host)")
    args = ap.parse_args()
    params = load_params(args.params)
    b, v = params.baselines, params.validate
    commands = paper_node_commands(params)
    q = tuple(q_from_set(params, "manual"))
    simulate(validation_run(params, "manual", q, commands[0]))              # compile / warm up
    start = time.perf_counter()
    for k in range(args.rollouts):
        simulate(validation_run(params, "manual", q, commands[k % len(commands)], seed_index=k))
    per_rollout = (time.perf_counter() - start) / args.rollouts

    overhead = {name: float(np.mean(tuner_overhead(params, name, 2 * b.cmaes_population)))
                for name in ("random", "cmaes")}
    bo = tuner_overhead(params, "bo", args.bo_trials)
    bo_node_s = bo_total(bo, b.budget, b.bo_startup_trials)

    nodes = nodes_for(params)
    n_bo = len(nodes) if b.bo_nodes == 0 else min(b.bo_nodes, len(nodes))
    searching = [t for t in b.tuners if t in ("random", "cmaes")]
    base_rollouts = b.budget * (len(nodes) * len(searching) + (n_bo if "bo" in b.tuners else 0))
    vx_axis, vy_axis = node_axes(params.grid)
    optimised = pl.DataFrame([{"node_vx": x, "node_vy": y, **dict(zip(Q_COLUMNS, q, strict=True))}
                              for x in vx_axis for y in vy_axis])
    tuned = pl.DataFrame([{"node_vx": c[0], "node_vy": c[1], "tuner": t, **dict(zip(Q_COLUMNS, q, strict=True))}
                          for i, c in enumerate(nodes) for t in b.tuners if t != "bo" or i < n_bo])
    val_rollouts = len(jobs_for(params, optimised, tuned))                # exactly what validate simulates
    grid_nodes = optimised.height
    workers_b, workers_v = local_workers(b.workers), local_workers(v.workers)
    speed = lambda w: w * (EFFICIENCY_2 if w > 1 else 1.0)              # noqa: E731
    base_s = base_rollouts * per_rollout / speed(workers_b) + n_bo * bo_node_s + sum(
        overhead[t] * b.budget * len(nodes) for t in searching)
    val_s = val_rollouts * per_rollout / speed(workers_v)
    print(f"one validation rollout ({v.duration_s} s, 1 process): {per_rollout * 1e3:.0f} ms "
          f"(mean of {args.rollouts})")
    print("tuner overhead per evaluation: " + ", ".join(f"{k} {s * 1e3:.2f} ms" for k, s in overhead.items())
          + f", bo {np.mean(bo) * 1e3:.0f} ms over {args.bo_trials} trials (last {bo[-1] * 1e3:.0f} ms); "
          f"bo over a {b.budget}-trial node (extrapolated): {bo_node_s:.0f} s")
    print("\n| stage | rollouts | projected wall |\n|---|---:|---:|")
    print(f"| baselines ({len(nodes)} nodes, {', '.join(searching)}; bo at {n_bo}) | {base_rollouts:,} | "
          f"{base_s / 60:.1f} min (bo's GP {n_bo * bo_node_s / 60:.1f} min) |")
    print(f"| validate ({grid_nodes} grid nodes, {v.seeds} seeds) | {val_rollouts:,} | {val_s / 60:.1f} min |")
    total = (base_s + val_s) / 60
    print(f"| both | {base_rollouts + val_rollouts:,} | {total:.1f} min ({'within' if total <= 25 else 'OVER'} "
          "the 25 min target) |")
    path = Path(args.collect_run_json)
    run = json.loads(path.read_text()) if path.is_file() else {}
    simulated = sum(h["rollouts"] for h in run.get("hosts", {}).values())
    if simulated and run.get("wall_s", 0) > 0:       # a run that kept every shard measured no rate
        rate = simulated / run["wall_s"]
        at_rate = ((base_rollouts + val_rollouts) / rate + n_bo * bo_node_s) / 60
        print(f"\nAt the paper-scale collection's measured rate ({path}: {rate:.1f} rollouts/s on all workers, "
              f"MCAP logging included) instead of this run's: {at_rate:.1f} min for both, BO's GP as measured here "
              f"({'within' if at_rate <= 25 else 'OVER'} 25 min).")


if __name__ == "__main__":
    main()
