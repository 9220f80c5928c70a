"""Cost per tick of a --profile rollout against a constant-command one, measured in one run.

    .venv/bin/python bench/bench_profile.py [--params params.yaml] [--duration 10] [--repeats 2]

Per repeat, alternating, three rollouts of the same length under the reference Q:
  * ``constant``: a constant command (0.35, 0) m/s (the plain path, no profile);
  * ``as-profile``: the same constant command given as a one-knot profile: the same trajectory
    bit for bit, so the ratio to ``constant`` is the cost of the profile hook alone;
  * ``steps``: the built-in ``steps`` profile (a command that changes 12 times).
Prints the median wall time per tick of each and the ratios to ``constant`` (target <= 1, within
the noise of a shared machine: compare the ratios, not the absolute times).
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from quad.config import load_params, q_from_set
from quad.sim.profile import from_columns, resolve
from quad.sim.rollout import rollout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    params = load_params(args.params)
    q = np.array(q_from_set(params, "reference"))
    command = (0.35, 0.0)
    cases = {"constant": None, "as-profile": from_columns("constant", [0.0], [command[0]], [command[1]]),
             "steps": resolve("steps", args.duration)}
    rollout(params=params, q_diag=q, command_xy=command, duration_s=0.5, profile=cases["steps"])   # compile, warm
    per_tick: dict[str, list[float]] = {name: [] for name in cases}
    states = {}
    for _ in range(args.repeats):
        for name, profile in cases.items():
            r = rollout(params=params, q_diag=q, command_xy=command, duration_s=args.duration, profile=profile)
            per_tick[name].append(r.wall_s / r.time_s.size)
            states[name] = (r.state.tobytes(), bool(r.fell))
    base = statistics.median(per_tick["constant"])
    print(f"{args.duration:g} s rollouts, {args.repeats} repeats each (median per tick):")
    for name, values in per_tick.items():
        med = statistics.median(values)
        print(f"  {name:<11} {med * 1e6:8.1f} us/tick   ratio to constant {med / base:5.3f}"
              f"   fell: {states[name][1]}")
    print(f"  as-profile trajectory identical to constant: {states['as-profile'][0] == states['constant'][0]}")


if __name__ == "__main__":
    main()
