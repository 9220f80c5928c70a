"""What the online estimate costs the load schedule against the true payload, by rollout length.

    .venv/bin/python studies/estimate_gap.py [--payload 10] [--seeds 12] [--durations 3,9]

Runs the adaptive schedule (data/adaptive_q.parquet) at adaptive.validate's commands with the payload
on from the start (an offset per seed, robust_validate's), on the online estimate and on the true
payload (``oracle_load``), on the same paired seeds, for each duration, and prints the mean composite
of each and how much better the oracle is (mean and sd of the per-seed difference, %). The estimate
reads 0 until a whole gait cycle has passed and settles 0.3-0.45 s later, so a gap that comes from
that start shrinks as the rollout grows; one that comes from tuning at the true payload would not.
"""

from __future__ import annotations

import argparse

import polars as pl

from quad.compare.paired_runs import Run, run_all, seed_of, table, with_noise
from quad.config import load_params
from quad.methods.adaptive_validate import commands
from quad.methods.robust_validate import payload_offset_B_m
from quad.parallel import executor_spec
from quad.sim.disturbance import with_disturbance
from quad.store.load_q_table import LoadQSchedule


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--payload", type=float, default=10.0)
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--durations", default="3,9")
    args = ap.parse_args()
    params = load_params("params.yaml")
    schedule = LoadQSchedule.load("data/adaptive_q.parquet")
    base = with_noise(params, params.adaptive.validate.initial_joint_noise_rad)
    durations = [float(d) for d in args.durations.split(",")]
    runs = []
    for duration in durations:
        for command in commands(params):
            for j in range(args.seeds):
                offset = payload_offset_B_m(params, j)
                loaded = with_disturbance(base, payload_kg=args.payload, payload_offset_B_m=offset)
                runs += [Run(params=loaded, method=name, seed_index=j, seed=seed_of(params.adaptive.validate.seed, j),
                             duration_s=duration, labels=(("duration_s", duration), ("vx", command[0]),
                                                          ("vy", command[1])),
                             command=command, load_schedule=schedule, oracle_load=oracle)
                         for name, oracle in (("estimate", False), ("oracle", True))]
    frame = table(run_all(runs, executor_spec(params.collect, 0), log=lambda line: None))
    key = ["vx", "vy", "seed_index"]
    for duration in durations:
        at = frame.filter(pl.col("duration_s") == duration)
        est = at.filter(pl.col("method") == "estimate").sort(key)["e_composite"].to_numpy()
        ora = at.filter(pl.col("method") == "oracle").sort(key)["e_composite"].to_numpy()
        gap = 100.0 * (est - ora) / est
        print(f"{duration:g} s at {args.payload:g} kg: estimate {est.mean():.3f}, oracle {ora.mean():.3f}, oracle "
              f"better by {gap.mean():.1f} % (sd {gap.std():.1f}), falls {int(at['fell'].sum())} of {at.height}")


if __name__ == "__main__":
    main()
