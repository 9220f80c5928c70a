"""The `quad` command.

    quad sim --vx VX --vy VY [--duration S] [--q manual|reference|Q1,...,Q12] [--params FILE] [--json]

Bad input (a params file that does not validate, a malformed --q) is reported in
one line on stderr, naming the field and value, with exit status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from quad.config import STATE_NAMES, ConfigError, Params, load_params, q_from_set


def parse_q(text: str, params: Params) -> np.ndarray:
    """A named Q set of mpc.q_sets, or 12 comma-separated weights in eq. 6 order -> (12,)."""
    if text in params.mpc.q_sets:
        return np.array(q_from_set(params, text))
    parts = text.split(",")
    if len(parts) != len(STATE_NAMES):
        raise ConfigError(
            f"--q: {text!r} is neither a Q set ({', '.join(sorted(params.mpc.q_sets))}) nor 12 comma-separated "
            f"weights in the order {','.join(STATE_NAMES)}")
    try:
        q = np.array([float(v) for v in parts])
    except ValueError:
        raise ConfigError(f"--q: {text!r} contains a value that is not a number") from None
    bad = [f"{n}={v!r}" for n, v in zip(STATE_NAMES, q, strict=True) if not (math.isfinite(v) and v >= 0)]
    if bad:
        raise ConfigError(f"--q: weights must be finite and >= 0, got {', '.join(bad)}")
    return q


def _sim(args: argparse.Namespace) -> int:
    from quad.sim.rollout import rollout
    from quad.sim.summary import summarize

    params = load_params(args.params)
    q = parse_q(args.q, params)
    for name in ("vx", "vy", "duration"):
        value = getattr(args, name)
        if not math.isfinite(value):
            raise ConfigError(f"--{name}: must be finite, got {value!r}")
    if args.duration <= 0:
        raise ConfigError(f"--duration: must be positive, got {args.duration!r}")
    result = rollout(params=params, q_diag=q, command_xy=(args.vx, args.vy), duration_s=args.duration,
                     seed=args.seed)
    summary = summarize(result, params)
    if args.json:
        print(json.dumps(summary))
    else:
        _print_human(summary, (args.vx, args.vy))
    return 0


def _print_human(s: dict, command: tuple[float, float]) -> None:
    status = f"FELL at {s['fall_time_s']:.2f} s" if s["fell"] else "walked"
    print(f"{status}: {s['duration_s']:.2f} s at command ({command[0]:+.2f}, {command[1]:+.2f}) m/s")
    print(f"  mean velocity (2nd half)  ({s['mean_velocity'][0]:+.3f}, {s['mean_velocity'][1]:+.3f}) m/s")
    print(f"  mean COM height           {s['mean_height']:.3f} m (desired {s['desired_height']:.3f})")
    print(f"  max |roll|, |pitch|       {s['max_tilt']:.3f} rad")
    print(f"  composite error norm      {s['composite']:.3f}")
    print("  error norms               " + ", ".join(f"{k} {v:.3f}" for k, v in s["error_norms"].items()))
    print(f"  MPC build+solve median    {s['mpc_solve_ms_median']:.3f} ms, failures {s['mpc_failures']}")
    print(f"  wall time                 {s['wall_s']:.2f} s")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="quad", description="Convex-MPC Go2 study: simulate, collect, tune.")
    sub = ap.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("sim", help="simulate one closed-loop rollout and print its summary")
    sim.add_argument("--vx", type=float, required=True, help="commanded COM velocity x, m/s (world)")
    sim.add_argument("--vy", type=float, required=True, help="commanded COM velocity y, m/s (world)")
    sim.add_argument("--duration", type=float, default=10.0, help="seconds, rounded to whole gait cycles")
    sim.add_argument("--q", default="reference", help="Q set name, or 12 weights in eq. 6 order")
    sim.add_argument("--params", default="params.yaml", help="params file (default ./params.yaml)")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--json", action="store_true", help="print exactly one JSON object")
    sim.set_defaults(func=_sim)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"quad {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
