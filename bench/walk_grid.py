"""Walk the 25-command grid of the controller issue and print a Markdown table.

    .venv/bin/python bench/walk_grid.py [--q reference|manual|Q1,...,Q12] [--duration 10] [--params params.yaml]

Runs the rollouts on all cores (one process each; importing quad pins BLAS to one thread).
"""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor

from quad.cli import parse_q
from quad.config import load_params
from quad.sim.rollout import rollout
from quad.sim.summary import summarize, walks

GRID_VX = (-0.7, -0.35, 0.0, 0.35, 0.7)
GRID_VY = (-0.6, -0.3, 0.0, 0.3, 0.6)


def _one(job):
    params_path, q, vx, vy, duration = job
    params = load_params(params_path)
    summary = summarize(rollout(params=params, q_diag=q, command_xy=(vx, vy), duration_s=duration), params)
    return vx, vy, summary, walks(summary, (vx, vy))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--q", default="reference")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--vx", type=float, nargs="*", default=GRID_VX)
    ap.add_argument("--vy", type=float, nargs="*", default=GRID_VY)
    args = ap.parse_args()
    params = load_params(args.params)
    q = parse_q(args.q, params)
    jobs = [(args.params, q, vx, vy, args.duration) for vx in args.vx for vy in args.vy]
    print(f"Q = {args.q}; {args.duration:g} s trot; criteria over the second half\n")
    print("| vx | vy | walks | mean vx | mean vy | mean height | max tilt | composite | note |")
    print("|---:|---:|:---:|---:|---:|---:|---:|---:|---|")
    passed = 0
    with ProcessPoolExecutor(args.workers) as pool:
        for vx, vy, s, problems in pool.map(_one, jobs):
            passed += not problems
            mv = s["mean_velocity"]
            print(f"| {vx:+.2f} | {vy:+.2f} | {'yes' if not problems else 'no'} | {mv[0]:+.3f} | {mv[1]:+.3f} | "
                  f"{s['mean_height']:.3f} | {s['max_tilt']:.3f} | {s['composite']:.2f} | {'; '.join(problems)} |",
                  flush=True)
    print(f"\n{passed}/{len(jobs)} commands walk within the criteria")


if __name__ == "__main__":
    main()
