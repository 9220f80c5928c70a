"""The `quad` command.

    quad sim (--vx VX --vy VY | --profile ramp|steps|figure8|FILE) [--duration S]
             [--q manual|reference|Q1,...,Q12 | --q-schedule FILE] [--params FILE] [--json]
             [--payload KG] [--friction MU] [--push NS] [--mcap OUT.mcap] [--rrd OUT.rrd]
    quad view LOG.mcap [--rollout ID] [--rrd OUT.rrd]

Bad input (a params file that does not validate, a malformed --q) is reported in
one line on stderr, naming the field and value, with exit status 2.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from pathlib import Path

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

    params = _with_disturbance(load_params(args.params), args)
    profile = _profile(args)
    schedule = None
    if args.q_schedule is not None:
        from quad.pipeline.optimise import QSchedule

        if args.q is not None:
            raise ConfigError("--q and --q-schedule: give one of them, not both")
        try:
            schedule = QSchedule.load(args.q_schedule)
        except ValueError as exc:
            raise ConfigError(f"--q-schedule: {exc}") from None
    q = parse_q(args.q or "reference", params) if schedule is None else None
    for name in ("vx", "vy", "duration"):
        value = getattr(args, name)
        if value is None:
            continue
        if not math.isfinite(value):
            raise ConfigError(f"--{name}: must be finite, got {value!r}")
    if args.duration <= 0:
        raise ConfigError(f"--duration: must be positive, got {args.duration!r}")
    for name in ("mcap", "rrd"):
        out = getattr(args, name)
        if out and Path(out).exists():
            raise ConfigError(f"--{name}: {out} exists; choose a new file (logs are never overwritten)")
    command = (args.vx, args.vy) if profile is None else tuple(profile(0.0).tolist())
    if schedule is not None:
        q = schedule(np.array(command))  # settling Q; the schedule then sets Q at every MPC step
    result = rollout(params=params, q_diag=q, command_xy=command, duration_s=args.duration,
                     seed=args.seed, q_schedule=schedule, profile=profile)
    summary = summarize(result, params)
    if args.mcap or args.rrd:
        from quad.recording.mcap_log import ShardWriter, from_result

        meta = {"q": [float(v) for v in q], "command": list(command), "seed": args.seed,
                "status": "fell" if result.fell else "ok", "fell": bool(result.fell),
                "params_hash": params_hash(args.params), "q_schedule": args.q_schedule, "profile": args.profile}
        log = from_result(result, every_ticks=params.recording.single_run_every_ticks, meta=meta)
        if args.mcap:
            with ShardWriter(args.mcap) as writer:
                writer.add(0, log)
        if args.rrd:
            from quad.recording.rerun_log import write_rrd

            tag = f"{command[0]:+.2f}-{command[1]:+.2f}" if profile is None else f"profile-{Path(profile.name).stem}"
            recording_id = f"quad-sim-{params_hash(args.params)[:8]}-{tag}"
            write_rrd(log, args.rrd, recording_id=recording_id, tick_s=params.sim.control_tick_s)
    if profile is not None:
        summary["profile"] = profile.name
    if args.json:
        print(json.dumps(summary))
    else:
        _print_human(summary, command if profile is None else None)
    return 0


def _profile(args: argparse.Namespace):
    """The --profile (a built-in name or a CSV/YAML file), checked against --duration; or None
    when --vx and --vy give a constant command."""
    if args.profile is None:
        if args.vx is None or args.vy is None:
            raise ConfigError("--vx and --vy (a constant command) or --profile: one of them is required")
        return None
    if args.vx is not None or args.vy is not None:
        raise ConfigError("--profile and --vx/--vy: give one of them, not both")
    from quad.sim.profile import ProfileError, resolve

    try:
        return resolve(args.profile, args.duration if math.isfinite(args.duration) else None)
    except ProfileError as exc:
        raise ConfigError(str(exc)) from None


DISTURBANCE_OPTIONS = {"payload": "payload_kg", "friction": "friction_coefficient", "push": "push_impulse_Ns"}
"""quad sim's disturbance options and the sim.disturbance fields they set."""


def _with_disturbance(params: Params, args: argparse.Namespace) -> Params:
    """params with sim.disturbance fields overridden by --payload, --friction, --push (checked
    against the fields' bounds, one line naming the option)."""
    import dataclasses

    from quad.config.controller import DisturbanceConfig

    changes = {}
    for option, name in DISTURBANCE_OPTIONS.items():
        value = getattr(args, option)
        if value is None:
            continue
        meta = DisturbanceConfig.__dataclass_fields__[name].metadata
        if not (math.isfinite(value) and meta["lo"] <= value <= meta["hi"]):
            raise ConfigError(f"--{option}: {value!r} is outside [{meta['lo']}, {meta['hi']}] {meta['unit']}")
        changes[name] = value
    if not changes:
        return params
    sim = dataclasses.replace(params.sim, disturbance=dataclasses.replace(params.sim.disturbance, **changes))
    return dataclasses.replace(params, sim=sim)


def params_hash(path: str) -> str:
    """sha256 of the params file's bytes (recorded with every log)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _view(args: argparse.Namespace) -> int:
    from quad.recording.mcap_log import RecordingError, list_rollouts, read_rollout
    from quad.recording.rerun_log import write_rrd

    try:
        metas = list_rollouts(args.log)
        rollout_id = args.rollout if args.rollout is not None else min(metas, default=None)
        if rollout_id is None:
            raise RecordingError(f"{args.log}: holds no rollout")
        log = read_rollout(args.log, rollout_id)
    except RecordingError as exc:
        raise ConfigError(str(exc)) from None
    recording_id = f"quad-{Path(args.log).stem}-rollout-{rollout_id}"
    if args.rrd:
        if Path(args.rrd).exists():
            raise ConfigError(f"--rrd: {args.rrd} exists; choose a new file")
        write_rrd(log, args.rrd, recording_id=recording_id)
        print(f"wrote {args.rrd} (rollout {rollout_id} of {args.log}); open it with: rerun {args.rrd}")
        return 0
    import rerun as rr

    from quad.recording.rerun_log import blueprint, log_to

    rec = rr.RecordingStream("quad", recording_id=recording_id)
    try:
        rec.spawn()
    except Exception as exc:  # no viewer on this machine
        raise ConfigError(f"cannot open a Rerun viewer here ({exc}); use --rrd OUT.rrd") from None
    rec.send_blueprint(blueprint())
    log_to(rec, log)
    rec.flush()
    return 0


def _print_human(s: dict, command: tuple[float, float] | None) -> None:
    status = f"FELL at {s['fall_time_s']:.2f} s" if s["fell"] else "walked"
    where = f"command ({command[0]:+.2f}, {command[1]:+.2f}) m/s" if command is not None else f"profile {s['profile']}"
    print(f"{status}: {s['duration_s']:.2f} s at {where}")
    print(f"  mean velocity (2nd half)  ({s['mean_velocity'][0]:+.3f}, {s['mean_velocity'][1]:+.3f}) m/s")
    print(f"  mean COM height           {s['mean_height']:.3f} m (desired {s['desired_height']:.3f})")
    print(f"  max |roll|, |pitch|       {s['max_tilt']:.3f} rad")
    print(f"  composite error norm      {s['composite']:.3f}")
    print("  error norms               " + ", ".join(f"{k} {v:.3f}" for k, v in s["error_norms"].items()))
    print(f"  MPC build+solve median    {s['mpc_solve_ms_median']:.3f} ms, failures {s['mpc_failures']}")
    print(f"  wall time                 {s['wall_s']:.2f} s")


def _add_adaptation_options(sim: argparse.ArgumentParser) -> None:
    sim.add_argument("--profile", default=None, metavar="NAME|FILE",
                     help="a command that changes over time instead of --vx/--vy: ramp, steps, figure8, or a "
                          "CSV/YAML table of t_s,vx_mps,vy_mps (README)")
    sim.add_argument("--payload", type=float, default=None, metavar="KG",
                     help="sim.disturbance.payload_kg: a mass on the trunk (at payload_offset_B_m)")
    sim.add_argument("--friction", type=float, default=None, metavar="MU",
                     help="sim.disturbance.friction_coefficient: feet and floor sliding friction")
    sim.add_argument("--push", type=float, default=None, metavar="NS",
                     help="sim.disturbance.push_impulse_Ns: a push on the trunk (time, direction from params)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="quad", description="Convex-MPC Go2 study: simulate, collect, tune.")
    sub = ap.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("sim", help="simulate one closed-loop rollout and print its summary")
    sim.add_argument("--vx", type=float, default=None, help="commanded COM velocity x, m/s (world)")
    sim.add_argument("--vy", type=float, default=None, help="commanded COM velocity y, m/s (world)")
    _add_adaptation_options(sim)
    sim.add_argument("--duration", type=float, default=10.0, help="seconds, rounded to whole gait cycles")
    sim.add_argument("--q", default=None, help="Q set name, or 12 weights in eq. 6 order (default: reference)")
    sim.add_argument("--q-schedule", default=None, metavar="FILE",
                     help="Q from the optimise stage's table (data/optimised_q.parquet), interpolated at the command")
    sim.add_argument("--params", default="params.yaml", help="params file (default ./params.yaml)")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--json", action="store_true", help="print exactly one JSON object")
    sim.add_argument("--mcap", default=None, help="also log the rollout (every tick) to this MCAP file")
    sim.add_argument("--rrd", default=None, help="also write a Rerun recording of the rollout")
    sim.set_defaults(func=_sim)
    view = sub.add_parser("view", help="open a logged rollout in Rerun (or write it as .rrd)")
    view.add_argument("log", help="an MCAP log or shard written by quad")
    view.add_argument("--rollout", type=int, default=None, help="rollout id (default: the first)")
    view.add_argument("--rrd", default=None, help="write this .rrd instead of opening the viewer")
    view.set_defaults(func=_view)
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
