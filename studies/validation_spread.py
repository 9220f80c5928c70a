"""The composite's spread over validation seeds, per initial-joint-noise level (how validate's default was chosen).

    .venv/bin/python studies/validation_spread.py [--noise 0.02 0.05 0.1] [--seeds 8] [--q-set manual]

For each noise std (rad) and each command, runs --seeds rollouts of validate.duration_s that differ only in
their seeded initial joint angles (quad.study.validate.validation_run, the stage's own rollout) and prints the
composite's mean, std, std/mean, range and falls. About 0.1-0.6 s a rollout (idle vs loaded 2-core VM).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from quad.compare.paired_runs import simulate
from quad.config import load_params, q_from_set
from quad.study.validate import validation_run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--noise", type=float, nargs="+", default=[0.02, 0.05, 0.1])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--q-set", default="manual")
    ap.add_argument("--commands", type=float, nargs="+", default=[0.7, 0.0, 0.0, 0.2, -0.7, 0.6],
                    help="vx vy pairs, m/s")
    args = ap.parse_args()
    params = load_params(args.params)
    q = tuple(q_from_set(params, args.q_set))
    commands = list(zip(args.commands[::2], args.commands[1::2], strict=True))
    print("| noise (rad) | command | mean | std | std/mean | range | falls |\n|---|---|---:|---:|---:|---|---:|")
    for noise in args.noise:
        p = dataclasses.replace(params, validate=dataclasses.replace(params.validate, initial_joint_noise_rad=noise))
        for command in commands:
            out = [simulate(validation_run(p, args.q_set, q, command, seed_index=k)) for k in range(args.seeds)]
            c = np.array([o.composite for o in out])
            sd = c.std(ddof=1)
            print(f"| {noise} | {command} | {c.mean():.3f} | {sd:.4f} | {100 * sd / c.mean():.2f} % "
                  f"| {c.min():.3f}-{c.max():.3f} | {sum(o.fell for o in out)} |", flush=True)


if __name__ == "__main__":
    main()
