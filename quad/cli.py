"""The `quad` command.

    quad sim (--vx VX --vy VY | --profile ramp|steps|figure8|FILE) [--duration S]
             [--q manual|reference|Q1,...,Q12 | --q-schedule FILE] [--params FILE] [--seed N] [--json]
             [--payload KG] [--friction MU] [--push NS] [--mcap OUT.mcap] [--rrd OUT.rrd] [--force]
    quad view LOG.mcap [--rollout ID] [--rrd OUT.rrd] [--force] [--bind ADDR] [--port PORT]

Bad input (a params file that does not validate, a malformed --q, a command or duration out of
bounds, an output path that cannot be written or already exists) is reported in one line on
stderr, naming the option and value, with exit status 2, before any simulation: every argument
check of `quad sim` is in :func:`check_sim_args`, of its outputs in :func:`check_outputs`.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import signal
import sys
import tempfile
from pathlib import Path

import numpy as np

from quad.config import STATE_NAMES, CollectConfig, ConfigError, Params, load_params, q_from_set
from quad.config.fields import Q_MAX, short
from quad.config.tree import check_stand_command, qp_problem
from quad.pipeline.io import InputFileError, atomic_path, read_input_bytes, special_kind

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
    check_stand_command(params, commands, where)
    check_outputs({"--mcap": args.mcap, "--rrd": args.rrd}, inputs=(args.params, args.q_schedule), force=args.force)
    if args.q is not None and args.q_schedule is not None:
        raise ConfigError("--q and --q-schedule: give one of them, not both")
    schedule = None
    if args.q_schedule is not None:
        from quad.pipeline.q_table import read_q_table

        try:
            table = read_q_table(args.q_schedule)  # checked before torch is imported (for QSchedule)
        except ValueError as exc:
            raise ConfigError(f"--q-schedule: {exc}") from None
        from quad.pipeline.optimise import QSchedule

        schedule = QSchedule(table, args.q_schedule)
    q = parse_q("reference" if args.q is None else args.q, params) if schedule is None else None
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


def _sim(args: argparse.Namespace) -> int:
    params = _with_disturbance(load_params(args.params), args)
    q, schedule, profile, command = check_sim_args(args, params)
    from quad.sim.rollout import rollout
    from quad.sim.summary import summarize

    if schedule is not None:
        q = schedule(np.array(command))  # settling Q; the schedule then sets Q at every MPC step
    result = rollout(params=params, q_diag=q, command_xy=command, duration_s=args.duration,
                     seed=args.seed, q_schedule=schedule, profile=profile)
    summary = summarize(result, params)
    if profile is not None:
        summary["profile"] = profile.name
    if args.mcap or args.rrd:
        _write_logs(args, params, result, q, command, profile)
    if args.json:
        print(json.dumps(summary))
    else:
        _print_human(summary, command if profile is None else None)
    return 0


def _write_logs(args: argparse.Namespace, params: Params, result, q: np.ndarray, command, profile) -> None:
    from quad.recording.mcap_log import ShardWriter, from_result

    meta = {"q": [float(v) for v in q], "command": list(command), "seed": args.seed,
            "status": "fell" if result.fell else "ok", "fell": bool(result.fell),
            "params_hash": params_hash(args.params), "q_schedule": args.q_schedule, "profile": args.profile}
    log = from_result(result, every_ticks=params.recording.single_run_every_ticks, meta=meta)
    if args.mcap:
        with atomic_path(args.mcap, overwrite=args.force) as tmp, ShardWriter(tmp) as writer:
            writer.add(0, log)
    if args.rrd:
        from quad.recording.rerun_log import write_rrd

        tag = f"{command[0]:+.2f}-{command[1]:+.2f}" if profile is None else f"profile-{Path(profile.name).stem}"
        recording_id = f"quad-sim-{params_hash(args.params)[:8]}-{tag}"
        with atomic_path(args.rrd, overwrite=args.force) as tmp:
            write_rrd(log, tmp, recording_id=recording_id, tick_s=params.sim.control_tick_s)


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
    """sha256 of the params file's bytes (recorded with every log); read as load_params reads it."""
    from quad.config.yaml_strict import MAX_BYTES

    try:
        return hashlib.sha256(read_input_bytes(path, what="params file", max_bytes=MAX_BYTES)).hexdigest()
    except InputFileError as exc:
        raise ConfigError(str(exc)) from None


def _view(args: argparse.Namespace) -> int:
    log_path = Path(args.log)
    if log_path.is_dir():
        raise ConfigError(f"{short(args.log)}: is a directory; give one MCAP file (a shard or a quad sim --mcap log)")
    if not log_path.exists():
        raise ConfigError(f"{short(args.log)}: no such file")
    kind = special_kind(log_path)
    if kind is not None:  # a FIFO, a device: never opened (a FIFO would block)
        raise ConfigError(f"{short(args.log)}: not a regular file ({kind}); give one MCAP file")
    if args.rrd is not None:
        check_outputs({"--rrd": args.rrd}, inputs=(args.log,), force=args.force)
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
    recording_id = f"quad-{log_path.stem}-rollout-{rollout_id}"
    if args.rrd:
        with atomic_path(args.rrd, overwrite=args.force) as tmp:
            write_rrd(log, tmp, recording_id=recording_id)
        print(f"wrote {args.rrd} (rollout {rollout_id} of {args.log}); open it with: rerun {args.rrd}")
        return 0
    import rerun as rr

    from quad.recording.rerun_log import blueprint, log_to
    from quad.viewer import ViewerError, start_viewer

    if not 1 <= args.port <= 65535:
        raise ConfigError(f"--port: {args.port} is not a port number (1 to 65535)")
    try:
        url = start_viewer(bind=args.bind, port=args.port)
    except ViewerError as exc:
        raise ConfigError(f"cannot open a Rerun viewer here ({exc}); use --rrd OUT.rrd") from None
    rec = rr.RecordingStream("quad", recording_id=recording_id)
    rec.connect_grpc(url)
    rec.send_blueprint(blueprint())
    log_to(rec, log)
    rec.flush(timeout_sec=30.0)
    print(f"sent rollout {rollout_id} of {args.log} to the viewer at {url}")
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


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (exit 2), like every other error of the command."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {short(message, 200, quote=False)} (see {self.prog} --help)\n")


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
    ap = _Parser(prog="quad", description="Convex-MPC Go2 study: simulate, collect, tune.")
    sub = ap.add_subparsers(dest="command", required=True)
    vb, (dlo, dhi) = VELOCITY_BOUND_MPS, DURATION_BOUNDS_S
    sim = sub.add_parser("sim", help="simulate one closed-loop rollout and print its summary")
    sim.add_argument("--vx", type=float, default=None, help=f"commanded COM velocity x, m/s (world), |vx| <= {vb:g}")
    sim.add_argument("--vy", type=float, default=None, help=f"commanded COM velocity y, m/s (world), |vy| <= {vb:g}")
    _add_adaptation_options(sim)
    sim.add_argument("--duration", type=float, default=10.0,
                     help=f"seconds in [{dlo:g}, {dhi:g}], rounded to whole gait cycles")
    sim.add_argument("--q", default=None, help="Q set name, or 12 weights in eq. 6 order (default: reference)")
    sim.add_argument("--q-schedule", default=None, metavar="FILE",
                     help="Q from the optimise stage's table (data/optimised_q.parquet), interpolated at the command")
    sim.add_argument("--params", default="params.yaml", help="params file (default ./params.yaml)")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--json", action="store_true", help="print exactly one JSON object")
    sim.add_argument("--mcap", default=None, help="also log the rollout (every tick) to this MCAP file")
    sim.add_argument("--rrd", default=None, help="also write a Rerun recording of the rollout")
    sim.add_argument("--force", action="store_true", help="replace existing --mcap/--rrd files")
    sim.set_defaults(func=_sim)
    view = sub.add_parser("view", help="open a logged rollout in Rerun (or write it as .rrd)")
    view.add_argument("log", help="an MCAP log or shard written by quad")
    view.add_argument("--rollout", type=int, default=None, help="rollout id (default: the first)")
    view.add_argument("--rrd", default=None, help="write this .rrd instead of opening the viewer")
    view.add_argument("--force", action="store_true", help="replace an existing --rrd file")
    view.add_argument("--bind", default="127.0.0.1", help="address the viewer listens on (default loopback only)")
    view.add_argument("--port", type=int, default=9876, help="the viewer's port (default 9876, rerun's)")
    view.set_defaults(func=_view)
    return ap


def main(argv: list[str] | None = None, *, signal_mask: set | None = None) -> int:
    """Run one command; the exit status. SIGINT and SIGTERM end it as they end a stage: exit 130 or
    143, one ``quad sim: interrupted`` line, no traceback, no partial output left (the ``with`` blocks
    remove them first; quad.pipeline.stage.Interrupts). signal_mask: the mask to restore once the
    handlers are in place (quad.cli_entry holds the signals while the modules load)."""
    from quad.pipeline.stage import Interrupts

    given = sys.argv[1:] if argv is None else list(argv)
    interrupts = Interrupts(f"quad {given[0]}" if given and given[0] in ("sim", "view") else "quad")
    interrupts.install()
    try:
        if signal_mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, signal_mask)   # a signal held meanwhile lands here
        args = build_parser().parse_args(given)
        status = args.func(args)
        if interrupts.phase == "cleaning":      # a signal came, and its interrupt was lost on the way
            interrupts.interrupted()
        return status
    except BaseException as exc:
        # the signal's KeyboardInterrupt, or what became of it (an extension module being imported
        # turns it into an ImportError)
        if isinstance(exc, KeyboardInterrupt) or interrupts.phase == "cleaning":
            interrupts.interrupted()
        if isinstance(exc, ConfigError):
            print(f"quad {args.command}: error: {exc}", file=sys.stderr)
            return 2
        if isinstance(exc, OSError):            # e.g. the disk filled while writing a log
            print(f"quad {args.command}: error: {short(str(exc), 200, quote=False)}", file=sys.stderr)
            return 2
        raise
    finally:
        interrupts.restore()


if __name__ == "__main__":
    sys.exit(main())
