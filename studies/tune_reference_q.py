"""How the `reference` Q of params.yaml was chosen: coordinate search on a log scale.

    .venv/bin/python studies/tune_reference_q.py [--start reference] [--sweeps 3] [--duration 5]

Objective: the mean composite error norm over 9 commands, (vx, vy) in {-0.7, 0, 0.7} x
{-0.6, 0, 0.6} m/s, each a rollout of --duration s; a Q is admissible only if all 9 walk
within the issue's criteria (no fall; over the second half mean velocity within 0.1 m/s,
mean height within 0.03 m, |roll|, |pitch| <= 0.15 rad). Each sweep tries every weight x3 and
/3 (clamped to the study's [0.1, 100]) and keeps a change when it lowers the objective. It
prints every accepted step and the final Q as a params.yaml mapping.
"""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from quad.config import STATE_NAMES, load_params, q_from_set
from quad.sim.rollout import rollout
from quad.sim.summary import summarize, walks

COMMANDS = [(vx, vy) for vx in (-0.7, 0.0, 0.7) for vy in (-0.6, 0.0, 0.6)]
Q_MIN, Q_MAX = 0.1, 100.0


def _one(job):
    params_path, q, command, duration = job
    params = load_params(params_path)
    s = summarize(rollout(params=params, q_diag=np.asarray(q), command_xy=command, duration_s=duration), params)
    return s["composite"], not walks(s, command)


def evaluate(pool, params_path: str, q: np.ndarray, duration: float) -> float:
    """Mean composite over COMMANDS, or inf if any command fails the walking criteria."""
    results = list(pool.map(_one, [(params_path, tuple(q), c, duration) for c in COMMANDS]))
    if not all(ok for _, ok in results):
        return float("inf")
    return float(np.mean([c for c, _ in results]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--start", default="reference", help="Q set of params.yaml to start from")
    ap.add_argument("--sweeps", type=int, default=3)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    args = ap.parse_args()
    params = load_params(args.params)
    q = np.array(q_from_set(params, args.start))
    with ProcessPoolExecutor(args.workers) as pool:
        best = evaluate(pool, args.params, q, args.duration)
        print(f"start {args.start}: mean composite {best:.3f}", flush=True)
        for sweep in range(args.sweeps):
            improved = False
            for i, name in enumerate(STATE_NAMES):
                for factor in (3.0, 1.0 / 3.0):
                    trial = q.copy()
                    trial[i] = float(np.clip(q[i] * factor, Q_MIN, Q_MAX))
                    if trial[i] == q[i]:
                        continue
                    score = evaluate(pool, args.params, trial, args.duration)
                    if score < best:
                        q, best, improved = trial, score, True
                        print(f"sweep {sweep + 1}: {name} -> {q[i]:.4g}: mean composite {best:.3f}", flush=True)
                        break
            if not improved:
                break
    mapping = ", ".join(f"{n}: {v:.4g}" for n, v in zip(STATE_NAMES, q, strict=True))
    print(f"final mean composite {best:.3f}\nreference: {{{mapping}}}")


if __name__ == "__main__":
    main()
