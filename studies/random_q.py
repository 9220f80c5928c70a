"""Random-Q robustness: rollouts with Q_ii ~ U[0.1, 100] at random commands in the paper's range.

    .venv/bin/python studies/random_q.py [--n 200] [--durations 2 5] [--seed 0] [--stance jtf|wbic]

Prints, per duration, the fall rate and checks that no rollout raised or produced a NaN.
"""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from quad.config import load_params
from quad.sampling import draw_q_and_command
from quad.sim.rollout import rollout
from quad.study.controller_report import with_stance

Q_RANGE, VX_RANGE, VY_RANGE = (0.1, 100.0), (-0.7, 0.7), (-0.6, 0.6)


def one(job: tuple[str, str | None, int, int, float]) -> tuple[bool, bool]:
    """(fell, finite) of rollout ``index``."""
    params_path, stance, seed, index, duration = job
    params = load_params(params_path)
    if stance:
        params = with_stance(params, stance)
    q, command = draw_q_and_command(seed=seed, index=index, q_range=Q_RANGE, vx_range=VX_RANGE, vy_range=VY_RANGE)
    r = rollout(params=params, q_diag=q, command_xy=command, duration_s=duration)
    finite = all(np.all(np.isfinite(a)) for a in (r.state, r.forces_W, r.tau_Nm, r.q, r.qd))
    return r.fell, finite


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--durations", type=float, nargs="+", default=[2.0, 5.0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--stance", default=None, help="jtf or wbic (default: params)")
    args = ap.parse_args()
    with ProcessPoolExecutor(args.workers) as pool:
        for duration in args.durations:
            jobs = [(args.params, args.stance, args.seed, i, duration) for i in range(args.n)]
            results = list(pool.map(one, jobs, chunksize=4))
            falls = sum(f for f, _ in results)
            nonfinite = sum(not ok for _, ok in results)
            print(f"{duration:g} s: {args.n} rollouts, {falls} fell ({100 * falls / args.n:.1f} %), "
                  f"{nonfinite} with a NaN or inf, 0 exceptions", flush=True)


if __name__ == "__main__":
    main()
