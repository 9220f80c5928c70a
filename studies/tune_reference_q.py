"""How the `reference` Q sets of params.yaml were chosen: coordinate search on a log scale.

    .venv/bin/python studies/tune_reference_q.py [--start reference | --start 12,WEIGHTS] [--sweeps 3]
        [--duration 5] [--gait trot|pace|bound] [--robot go2|a1|PATH] [--factor 3] [--vy-max 0.6]

Objective, lexicographic: first the number of the 9 commands, (vx, vy) in {-0.7, 0, 0.7} x
{-V, 0, V} m/s (V = --vy-max, default 0.6), each a rollout of --duration s, that fail the
walking criteria (fall; over the second half mean velocity off by more than 0.1 m/s, mean
height by more than 0.03 m, |roll| or |pitch| above 0.15 rad), then the mean composite error
norm of those that walk. So a start that does not walk everywhere improves towards one that
does. Each sweep tries every weight times --factor and divided by it (clamped to the study's
[0.1, 100]) and keeps a change when it lowers the objective. --gait and --robot tune for another
gait (gait.kind) or robot (its SRBD figures and standing height derived from its MJCF,
quad.cli_checks.on_robot). It prints every accepted step and the final Q as a params.yaml mapping.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from quad.cli_checks import on_robot
from quad.config import STATE_NAMES, load_params, q_from_set
from quad.sim.rollout import rollout
from quad.sim.summary import summarize, walks


def commands(vy_max_mps: float) -> list[tuple[float, float]]:
    """The 9 commands: (vx, vy) in {-0.7, 0, 0.7} x {-vy_max, 0, vy_max} m/s."""
    return [(vx, vy) for vx in (-0.7, 0.0, 0.7) for vy in (-vy_max_mps, 0.0, vy_max_mps)]
Q_MIN, Q_MAX = 0.1, 100.0


def tuned_params(params_path: str, gait: str | None, robot: str | None):
    """params.yaml with gait.kind and robot.model replaced where given."""
    params = load_params(params_path)
    if gait is not None:
        params = dataclasses.replace(params, gait=dataclasses.replace(params.gait, kind=gait))
    if robot is not None:
        params = on_robot(params, robot)
    return params


def _one(job):
    params_path, gait, robot, q, command, duration = job
    params = tuned_params(params_path, gait, robot)
    s = summarize(rollout(params=params, q_diag=np.asarray(q), command_xy=command, duration_s=duration), params)
    return s["composite"], not walks(s, command)


def evaluate(pool, args, q: np.ndarray) -> tuple[int, float]:
    """(commands that fail the walking criteria, mean composite of those that walk)."""
    results = list(pool.map(_one, [(args.params, args.gait, args.robot, tuple(q), c, args.duration)
                                   for c in commands(args.vy_max)]))
    walking = [c for c, ok in results if ok]
    return sum(not ok for _, ok in results), float(np.mean(walking)) if walking else float("inf")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--start", default="reference", help="Q set of params.yaml to start from")
    ap.add_argument("--sweeps", type=int, default=3)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--gait", choices=("trot", "pace", "bound"))
    ap.add_argument("--robot")
    ap.add_argument("--factor", type=float, default=3.0)
    ap.add_argument("--vy-max", type=float, default=0.6, help="the commands' |vy|, m/s (a gait's range)")
    args = ap.parse_args()
    params = tuned_params(args.params, args.gait, args.robot)
    q = (np.array([float(v) for v in args.start.split(",")]) if "," in args.start
         else np.array(q_from_set(params, args.start)))
    with ProcessPoolExecutor(args.workers) as pool:
        best = evaluate(pool, args, q)
        print(f"start {args.start}: {best[0]} failing, mean composite {best[1]:.3f}", flush=True)
        for sweep in range(args.sweeps):
            improved = False
            for i, name in enumerate(STATE_NAMES):
                for factor in (args.factor, 1.0 / args.factor):
                    trial = q.copy()
                    trial[i] = float(np.clip(q[i] * factor, Q_MIN, Q_MAX))
                    if trial[i] == q[i]:
                        continue
                    score = evaluate(pool, args, trial)
                    if score < best:
                        q, best, improved = trial, score, True
                        print(f"sweep {sweep + 1}: {name} -> {q[i]:.4g}: {best[0]} failing, mean composite "
                              f"{best[1]:.3f}", flush=True)
                        break
            if not improved:
                break
    mapping = ", ".join(f"{n}: {v:.4g}" for n, v in zip(STATE_NAMES, q, strict=True))
    print(f"final: {best[0]} failing, mean composite {best[1]:.3f}\nreference: {{{mapping}}}")


if __name__ == "__main__":
    main()
