"""Every argument check of `quad sim` (:func:`check_sim_args`) and of its outputs (:func:`check_outputs`):
bad input is one line naming the option and value (a ConfigError, exit 2 in quad.cli), before any
simulation."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from quad.config import STATE_NAMES, CollectConfig, ConfigError, Params, q_from_set
from quad.config.commands import check_gait_command
from quad.config.fields import Q_MAX, short
from quad.config.tree import qp_problem, reference_q_set
from quad.store.io import special_kind

_COLLECT = {f.name: f.metadata for f in dataclasses.fields(CollectConfig)}
VELOCITY_BOUND_MPS = max(abs(_COLLECT["vx_range_mps"]["lo"]), abs(_COLLECT["vx_range_mps"]["hi"]))
"""|--vx|, |--vy| at most this (m/s): the bound of collect's command ranges."""
DURATION_BOUNDS_S = (_COLLECT["duration_s"]["lo"], _COLLECT["duration_s"]["hi"])
"""--duration within these (s): the bounds of collect.duration_s."""
SEED_BOUNDS = (_COLLECT["seed"]["lo"], _COLLECT["seed"]["hi"])


def parse_q(text: str, params: Params) -> np.ndarray:
    """A named Q set of mpc.q_sets, or 12 comma-separated weights in eq. 6 order -> (12,)."""
    if not text.strip():
        raise ConfigError(f"--q: empty; give a Q set ({', '.join(sorted(params.mpc.q_sets))}) or 12 weights")
    if text in params.mpc.q_sets:
        return np.array(q_from_set(params, text))
    parts = text.split(",")
    if len(parts) != len(STATE_NAMES):
        raise ConfigError(
            f"--q: {short(text)} is neither a Q set ({', '.join(sorted(params.mpc.q_sets))}) nor 12 comma-separated "
            f"weights in the order {','.join(STATE_NAMES)}")
    try:
        q = np.array([float(v) for v in parts])
    except ValueError:
        raise ConfigError(f"--q: {short(text)} contains a value that is not a number") from None
    bad = [f"{n}={float(v)!r}" for n, v in zip(STATE_NAMES, q, strict=True) if not (math.isfinite(v) and v >= 0)]
    if bad:
        raise ConfigError(f"--q: weights must be finite and >= 0, got {', '.join(bad)}")
    above = [f"{n}={float(v)!r}" for n, v in zip(STATE_NAMES, q, strict=True) if v > Q_MAX]
    if above:
        raise ConfigError(f"--q: weights must be at most {Q_MAX:g} (the bound of every Q), got "
                          f"{short(', '.join(above), 200, quote=False)}")
    return q


def check_sim_args(args: argparse.Namespace, params: Params):
    """Every check of `quad sim`'s arguments, before any work. Returns (q (12,) or None, schedule or None,
    profile or None, the command at t = 0 (vx, vy)).

    Raises ConfigError (one line); prints a warning for a command outside collect's (trained) ranges.
    """
    for name in ("vx", "vy", "duration"):
        value = getattr(args, name)
        if value is not None and not math.isfinite(value):
            raise ConfigError(f"--{name}: must be finite, got {value!r}")
    for name in ("vx", "vy"):
        value = getattr(args, name)
        if value is not None and abs(value) > VELOCITY_BOUND_MPS:
            raise ConfigError(f"--{name}: {value!r} m/s is outside [-{VELOCITY_BOUND_MPS:g}, "
                              f"{VELOCITY_BOUND_MPS:g}] m/s")
    lo, hi = DURATION_BOUNDS_S
    if not lo <= args.duration <= hi:
        raise ConfigError(f"--duration: {args.duration!r} s is outside [{lo:g}, {hi:g}] s")
    if not SEED_BOUNDS[0] <= args.seed <= SEED_BOUNDS[1]:
        raise ConfigError(f"--seed: {args.seed} is outside [{SEED_BOUNDS[0]}, {SEED_BOUNDS[1]}]")
    profile = _profile(args)
    commands = [(args.vx, args.vy)] if profile is None else _profile_commands(profile)
    where = "--vx/--vy" if profile is None else "--profile"
    for vx, vy in commands:
        if max(abs(vx), abs(vy)) > VELOCITY_BOUND_MPS:
            raise ConfigError(f"{where}: command ({vx:g}, {vy:g}) m/s is outside [-{VELOCITY_BOUND_MPS:g}, "
                              f"{VELOCITY_BOUND_MPS:g}] m/s")
    check_gait_command(params, commands, where)
    check_outputs({"--mcap": args.mcap, "--rrd": args.rrd}, inputs=(args.params, args.q_schedule), force=args.force)
    if args.q is not None and args.q_schedule is not None:
        raise ConfigError("--q and --q-schedule: give one of them, not both")
    check_payload_timing(params, args.duration)
    schedule = None
    if args.q_schedule is not None:
        schedule = _q_schedule(args.q_schedule)
    q = parse_q(reference_q_set(params) if args.q is None else args.q, params) if schedule is None else None
    problem = qp_problem(params, schedule.q_max() if schedule is not None else q,
                         "--q-schedule" if schedule is not None else "--q")
    if problem:
        raise ConfigError(problem)
    for i, name, (a, b) in ((0, "vx", params.collect.vx_range_mps), (1, "vy", params.collect.vy_range_mps)):
        value = max((c[i] for c in commands), key=lambda v: max(a - v, v - b))
        if not a <= value <= b:
            print(f"quad sim: warning: {where} {name} {value:g} m/s is outside the trained range "
                  f"collect.{name}_range_mps [{a:g}, {b:g}] m/s (the tuned Q and the network saw no such command)",
                  file=sys.stderr)
    return q, schedule, profile, commands[0] if profile is None else tuple(profile(0.0).tolist())


def _q_schedule(path: str):
    """The --q-schedule: a QSchedule over the command, or a LoadQSchedule over (command, load) when the
    table has a load_kg column (quad.store.load_q_table); ConfigError names the file and the problem."""
    from quad.store.load_q_table import LoadQSchedule, check_load_q_table, is_load_table
    from quad.store.q_table import QSchedule, check_q_table, read_table

    try:
        table = read_table(path, "Q schedule")
        if is_load_table(table):
            check_load_q_table(table, path)
            return LoadQSchedule(table, path)
        check_q_table(table, path)
    except ValueError as exc:
        raise ConfigError(f"--q-schedule: {exc}") from None
    return QSchedule(table, path)


def _profile_commands(profile) -> list[tuple[float, float]]:
    """The commands of a profile at its knots (piecewise linear: its extremes are among them)."""
    return [(float(vx), float(vy)) for vx, vy in profile.v_xy_mps]


def check_outputs(outputs: dict[str, str | None], *, inputs: tuple[str | None, ...], force: bool) -> None:
    """Each output path: distinct from the others and from the inputs, not a folder, not a device, FIFO
    or socket (nor a symlink to one) whatever ``force`` says, in a folder this process can write, and
    not an existing file unless ``force``. Raises ConfigError (one line)."""
    seen: dict[str, str] = {}
    given = {Path(p).resolve(): p for p in inputs if p}
    for option, out in outputs.items():
        if out is None:
            continue
        if not out:
            raise ConfigError(f"{option}: empty path")
        path = Path(out)
        real = str(path.resolve())
        if real in seen:
            raise ConfigError(f"{option}: {short(out)} is also the {seen[real]} path; give each output its own file")
        seen[real] = option
        if path.resolve() in given:
            raise ConfigError(f"{option}: {short(out)} is an input of this run")
        if path.is_dir():
            raise ConfigError(f"{option}: {short(out)} is a directory")
        kind = special_kind(path)
        if kind is not None:  # a device, a FIFO, a socket: a rename would replace it with a file
            raise ConfigError(f"{option}: {short(out)} is {kind}, not a regular file; it is never replaced, "
                              "even with --force")
        if (path.exists() or path.is_symlink()) and not force:
            raise ConfigError(f"{option}: {short(out)} exists; choose a new file or pass --force to replace it")
        folder = path.parent
        if folder.exists() and not folder.is_dir():
            raise ConfigError(f"{option}: {short(str(folder))} is not a folder")
        if not folder.is_dir():
            raise ConfigError(f"{option}: folder {short(str(folder))} does not exist")
        try:
            with tempfile.TemporaryFile(dir=folder):
                pass
        except OSError as exc:
            raise ConfigError(f"{option}: cannot write in {short(str(folder))} ({exc.strerror or exc})") from None


def on_robot(params: Params, model: str) -> Params:
    """params on robot.model ``model`` with its SRBD figures and standing height derived from its MJCF
    (params.yaml's numbers are those of its own robot), checked across sections."""
    from quad.config.tree import check_cross_fields
    from quad.robot.srbd import resolved

    robot = dataclasses.replace(params.robot, model=model, mass_kg=None, com_B_m=None, inertia_B_kgm2=None)
    out = resolved(dataclasses.replace(params, robot=robot, mpc=dataclasses.replace(params.mpc, desired_height_m=None)))
    check_cross_fields(out)
    return out


def with_robot_option(params: Params, args: argparse.Namespace) -> Params:
    """params with robot.model replaced by --robot NAME|PATH (:func:`on_robot`); the same robot as
    params.yaml's keeps params.yaml's figures."""
    if args.robot is None or args.robot == params.robot.model:
        return params
    try:
        return on_robot(params, args.robot)
    except ConfigError as exc:
        raise ConfigError(f"--robot: {exc}") from None


DISTURBANCE_OPTIONS = {"payload": "payload_kg", "friction": "friction_coefficient", "push": "push_impulse_Ns",
                       "payload_at": "payload_at_s", "payload_off": "payload_off_s"}
"""quad sim's disturbance options and the sim.disturbance fields they set."""


def option_in_bounds(flag: str, value: float, section: type, field: str) -> float:
    """``value`` of a command-line option that sets ``section``'s ``field``, within that field's
    declared bounds (quad.config.fields.param), else ConfigError naming the option (one line)."""
    meta = section.__dataclass_fields__[field].metadata
    if not (math.isfinite(value) and meta["lo"] <= value <= meta["hi"]):
        raise ConfigError(f"{flag}: {value!r} is outside [{meta['lo']}, {meta['hi']}] {meta['unit']}")
    return value


def with_disturbance_options(params: Params, args: argparse.Namespace) -> Params:
    """params with sim.disturbance fields overridden by --payload, --friction, --push, --payload-at,
    --payload-off (checked against the fields' bounds, one line naming the option), and mpc.adapt_mass
    set by --adapt-mass."""
    from quad.config.controller import DisturbanceConfig
    from quad.sim.disturbance import with_disturbance

    changes = {}
    for option, name in DISTURBANCE_OPTIONS.items():
        value = getattr(args, option)
        if value is None:
            continue
        changes[name] = option_in_bounds(f"--{option.replace('_', '-')}", value, DisturbanceConfig, name)
    if getattr(args, "adapt_mass", False):
        params = dataclasses.replace(params, mpc=dataclasses.replace(params.mpc, adapt_mass=True))
    return with_disturbance(params, **changes) if changes else params


def with_estimation_options(params: Params, args: argparse.Namespace) -> Params:
    """params with estimation.mode set to estimator by --estimator, and latency.sensor_ms and
    motor_ms both set by --latency-ms (each way; only with the estimator, which is what they delay;
    checked against the fields' bounds and the MPC's horizon, one line naming the option)."""
    from quad.config.sensing import LatencyConfig
    from quad.config.tree import check_estimation, check_latency

    estimator = getattr(args, "estimator", False) or params.estimation.mode == "estimator"
    latency_ms = getattr(args, "latency_ms", None)
    if latency_ms is not None and not estimator:
        raise ConfigError("--latency-ms: delays act on sensor records only: give --estimator too")
    if estimator:
        params = dataclasses.replace(params, estimation=dataclasses.replace(params.estimation, mode="estimator"))
        try:
            check_estimation(params)
        except ConfigError as exc:
            raise ConfigError(f"--estimator: {exc}") from None
    if latency_ms is not None:
        option_in_bounds("--latency-ms", latency_ms, LatencyConfig, "sensor_ms")
        params = dataclasses.replace(params, latency=LatencyConfig(sensor_ms=latency_ms, motor_ms=latency_ms))
        try:
            check_latency(params)
        except ConfigError as exc:
            raise ConfigError(f"--latency-ms: {exc}") from None
    return params


def check_payload_timing(params: Params, duration_s: float) -> None:
    """--payload-at / --payload-off (sim.disturbance.payload_at_s, payload_off_s) within the run, after
    each other, and only with a payload. Raises ConfigError (one line)."""
    from quad.sim.rollout import rollout_ticks

    d = params.sim.disturbance
    run_s = rollout_ticks(params, duration_s) * params.sim.control_tick_s
    for flag, value in (("--payload-at", d.payload_at_s), ("--payload-off", d.payload_off_s)):
        if value > 0 and d.payload_kg == 0:
            raise ConfigError(f"{flag}: {value:g} s, but there is no payload (give --payload KG)")
        if value >= run_s:
            raise ConfigError(f"{flag}: {value:g} s is not within the run ({run_s:g} s: --duration {duration_s:g} "
                              "rounded to whole gait cycles)")
    if 0 < d.payload_off_s <= d.payload_at_s:
        raise ConfigError(f"--payload-off: {d.payload_off_s:g} s is not after --payload-at {d.payload_at_s:g} s")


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
