"""Walk a command grid with one Q and one controller and print the Markdown table.

    .venv/bin/python bench/walk_grid.py [--q reference] [--stance wbic|jtf] [--duration 10] [--vx ...] [--vy ...]

(The README's full tables come from the `controller_report` DVC stage.)
"""

from __future__ import annotations

import argparse

from quad.config import load_params
from quad.pipeline.controller_report import grid_table, walk_grid


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--q", default="reference", help="a Q set of mpc.q_sets")
    ap.add_argument("--stance", default=None, help="jtf or wbic (default: params)")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--vx", type=float, nargs="+", default=[-0.7, -0.35, 0.0, 0.35, 0.7])
    ap.add_argument("--vy", type=float, nargs="+", default=[-0.6, -0.3, 0.0, 0.3, 0.6])
    args = ap.parse_args()
    stance = args.stance or load_params(args.params).control.stance
    rows = walk_grid(args.params, [(args.q, stance, (vx, vy)) for vx in args.vx for vy in args.vy],
                     args.duration, args.workers)
    print(f"Q = {args.q}, stance = {stance}, {args.duration:g} s\n\n{grid_table(rows)}\n")
    print(f"{sum(not r.problems for r in rows)}/{len(rows)} commands walk within the criteria")


if __name__ == "__main__":
    main()
