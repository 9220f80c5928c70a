"""The `quad` command.

    quad sim (--vx VX --vy VY | --profile ramp|steps|figure8|FILE) [--duration S]
             [--q manual|reference|Q1,...,Q12 | --q-schedule FILE] [--params FILE] [--seed N] [--json]
             [--payload KG [--payload-at S] [--payload-off S]] [--friction MU] [--push NS] [--adapt-mass]
             [--robot NAME|PATH] [--mcap OUT.mcap] [--rrd OUT.rrd] [--force]
    quad view LOG.mcap [--rollout ID] [--rrd OUT.rrd] [--force] [--bind ADDR] [--port PORT]

Bad input (a params file that does not validate, a malformed --q, a command or duration out of
bounds, an output path that cannot be written or already exists) is reported in one line on
stderr, naming the option and value, with exit status 2, before any simulation: every argument
check of `quad sim` is in quad.cli_checks.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import signal
import sys
from pathlib import Path

import numpy as np

from quad import cli_checks
from quad.cli_checks import (
    check_outputs,
    check_sim_args,
    with_disturbance_options,
    with_estimation_options,
    with_robot_option,
)
from quad.config import ConfigError, Params, load_params
from quad.config.fields import short
from quad.store.io import InputFileError, atomic_path, read_input_bytes, special_kind


def _sim(args: argparse.Namespace) -> int:
    params = with_estimation_options(with_disturbance_options(with_robot_option(load_params(args.params), args), args),
                                     args)
    q, schedule, profile, command = check_sim_args(args, params)
    from quad.robot.mjcf import load_robot

    for note in load_robot(params.robot.model, params.robot.names).layout.notes:
        print(f"robot: {params.robot.model}: {note}", file=sys.stderr)
    from quad.sim.rollout import rollout
    from quad.sim.summary import summarize
    from quad.store.load_q_table import LoadQSchedule

    by_load = isinstance(schedule, LoadQSchedule)
    if schedule is not None:     # settling Q; the schedule then sets Q at every MPC step
        q = schedule(np.array(command), 0.0) if by_load else schedule(np.array(command))
    result = rollout(params=params, q_diag=q, command_xy=command, duration_s=args.duration, seed=args.seed,
                     q_schedule=None if by_load else schedule, load_schedule=schedule if by_load else None,
                     profile=profile, estimate_load=True)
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
    from quad.recording.robot_meta import robot_record

    meta = {"q": [float(v) for v in q], "command": list(command), "seed": args.seed,
            "status": "fell" if result.fell else "ok", "fell": bool(result.fell),
            "params_hash": params_hash(args.params), "q_schedule": args.q_schedule, "profile": args.profile,
            **robot_record(params.robot), "adapt_mass": params.mpc.adapt_mass}
    log = from_result(result, every_ticks=params.recording.single_run_every_ticks, meta=meta)
    if args.mcap:
        with atomic_path(args.mcap, overwrite=args.force) as tmp, ShardWriter(tmp) as writer:
            writer.add(0, log)
    if args.rrd:
        from quad.recording.rerun_log import write_rrd

        tag = f"{command[0]:+.2f}-{command[1]:+.2f}" if profile is None else f"profile-{Path(profile.name).stem}"
        recording_id = f"quad-sim-{params_hash(args.params)[:8]}-{tag}"
        with atomic_path(args.rrd, overwrite=args.force) as tmp:
            write_rrd(log, tmp, recording_id=recording_id, tick_s=params.sim.control_tick_s,
                      robot_model=params.robot.model, names=params.robot.names)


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
    from quad.recording.robot_meta import logged_robot

    try:
        metas = list_rollouts(args.log)
        rollout_id = args.rollout if args.rollout is not None else min(metas, default=None)
        if rollout_id is None:
            raise RecordingError(f"{args.log}: holds no rollout")
        log = read_rollout(args.log, rollout_id)
    except RecordingError as exc:
        raise ConfigError(str(exc)) from None
    recording_id = f"quad-{log_path.stem}-rollout-{rollout_id}"
    robot = logged_robot(metas[rollout_id])
    if args.rrd:
        with atomic_path(args.rrd, overwrite=args.force) as tmp:
            write_rrd(log, tmp, recording_id=recording_id, robot_model=robot[0], names=robot[1])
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
    log_to(rec, log, robot_model=robot[0], names=robot[1])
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
    if s["load_estimate_kg"] is not None:
        print(f"  payload (end of run)      {s['payload_kg']:.2f} kg, estimated {s['load_estimate_kg']:.2f} kg"
              + (" (the MPC's mass follows it)" if s["adapt_mass"] else ""))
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
    sim.add_argument("--payload-at", type=float, default=None, metavar="S",
                     help="sim.disturbance.payload_at_s: put the payload on S seconds into the run (default: from "
                          "the start)")
    sim.add_argument("--payload-off", type=float, default=None, metavar="S",
                     help="sim.disturbance.payload_off_s: take it off again S seconds into the run")
    sim.add_argument("--adapt-mass", action="store_true",
                     help="mpc.adapt_mass: the MPC's SRBD mass follows the online payload estimate")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="quad", description="Convex-MPC Go2 study: simulate, collect, tune.")
    sub = ap.add_subparsers(dest="command", required=True)
    vb, (dlo, dhi) = cli_checks.VELOCITY_BOUND_MPS, cli_checks.DURATION_BOUNDS_S
    sim = sub.add_parser("sim", help="simulate one closed-loop rollout and print its summary")
    sim.add_argument("--estimator", action="store_true",
                     help="the controller on sensor records and the state estimator (estimation.mode: estimator; "
                          "docs/estimation.md)")
    sim.add_argument("--latency-ms", type=float, default=None, metavar="MS",
                     help="with --estimator: the delay each way, sensors to controller and controller to motors "
                          "(latency.sensor_ms, motor_ms; served in whole control ticks)")
    sim.add_argument("--robot", default=None, metavar="NAME|PATH",
                     help="robot.model for this run: go2, a1 or an MJCF file (its SRBD figures derived from it)")
    sim.add_argument("--vx", type=float, default=None, help=f"commanded COM velocity x, m/s (world), |vx| <= {vb:g}")
    sim.add_argument("--vy", type=float, default=None, help=f"commanded COM velocity y, m/s (world), |vy| <= {vb:g}")
    _add_adaptation_options(sim)
    sim.add_argument("--duration", type=float, default=10.0,
                     help=f"seconds in [{dlo:g}, {dhi:g}], rounded to whole gait cycles")
    sim.add_argument("--q", default=None, help="Q set name, or 12 weights in eq. 6 order (default: the robot's and "
                     "gait's reference Q set: reference, reference_a1, reference_pace, reference_bound)")
    sim.add_argument("--q-schedule", default=None, metavar="FILE",
                     help="Q from a stage's table, interpolated at the command (data/optimised_q.parquet) or at the "
                          "command and the online load estimate (data/adaptive_q.parquet)")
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
    remove them first; quad.stage.Interrupts). signal_mask: the mask to restore once the
    handlers are in place (quad.cli_entry holds the signals while the modules load)."""
    from quad.stage import Interrupts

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
