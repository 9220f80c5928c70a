"""How much does Q matter? Composite error over random Q at one command, for both controllers.

    .venv/bin/python studies/q_sensitivity.py [--n 12] [--vx 0.35] [--vy 0.3] [--duration 2]

Q_ii ~ U[0.1, 100] (seeded, the same Q for both controllers); prints mean, standard
deviation (also as % of the mean), min and max of the composite, and the falls.
"""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from quad.config import load_params
from quad.sampling import draw_q_and_command
from quad.sim.rollout import rollout
from quad.sim.summary import summarize
from quad.study.controller_report import with_stance


def _one(job):
    params_path, kind, index, command, duration = job
    params = with_stance(load_params(params_path), kind)
    q, _ = draw_q_and_command(seed=5, index=index, q_range=(0.1, 100.0), vx_range=(-0.7, 0.7), vy_range=(-0.6, 0.6))
    s = summarize(rollout(params=params, q_diag=q, command_xy=command, duration_s=duration), params)
    return s["composite"], s["fell"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--n", type=int, default=12)
    ap.add_argument("--vx", type=float, default=0.35)
    ap.add_argument("--vy", type=float, default=0.3)
    ap.add_argument("--duration", type=float, default=2.0)
    args = ap.parse_args()
    with ProcessPoolExecutor(os.cpu_count()) as pool:
        for kind in ("jtf", "wbic"):
            jobs = [(args.params, kind, i, (args.vx, args.vy), args.duration) for i in range(args.n)]
            results = list(pool.map(_one, jobs))
            c = np.array([r[0] for r in results])
            print(f"{kind:5s} composite over {args.n} random Q: mean {c.mean():.2f}, std {c.std():.3f} "
                  f"({100 * c.std() / c.mean():.1f} %), min {c.min():.2f}, max {c.max():.2f}, "
                  f"falls {sum(r[1] for r in results)}")


if __name__ == "__main__":
    main()
