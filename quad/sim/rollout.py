"""Closed-loop rollouts of the robot (robot.model: quad.robot.mjcf) in MuJoCo under the locomotion controller.

The simulator owns MjModel/MjData; the controller sees only the copies in an
:class:`~quad.control.types.Observation`. A rollout starts standing at the
desired height with zero velocity (feet placed on the floor by inverse
kinematics), optionally settles standing for ``sim.settle_s``, then runs a
whole number of gait cycles. Same inputs give bit-identical outputs.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import time
from collections.abc import Callable

import mujoco
import numpy as np

from quad.config import Params
from quad.control import tick_kernel
from quad.control.compiled import bind_kernel
from quad.control.locomotion import BoundTick, LocomotionController, TickBuffers, empty_observation
from quad.control.types import Observation
from quad.robot.model import Robot, robot_of
from quad.sim import disturbance, loop_kernels, native_step, observe_kernel
from quad.sim.load_tracking import VZ, LoadTracking
from quad.sim.profile import CommandProfile
from quad.sim.rollout_log import RolloutLog, RolloutResult


def rollout_ticks(params: Params, duration_s: float) -> int:
    """Ticks in a rollout of about ``duration_s``: rounded to whole gait cycles (at least one)."""
    cycle_ticks = params.gait.cycle_segments * params.ticks_per_mpc
    cycle_s = cycle_ticks * params.sim.control_tick_s
    return max(1, round(duration_s / cycle_s)) * cycle_ticks


def mj_views(data: mujoco.MjData) -> tuple[np.ndarray, ...]:
    """The MjData arrays the compiled observation reads (views, valid while ``data`` lives):
    qpos, qvel, xmat, xpos, site_xpos, cdof, subtree_com, M (CSR), qfrc_bias."""
    return (data.qpos, data.qvel, data.xmat, data.xpos, data.site_xpos, data.cdof, data.subtree_com, data.M,
            data.qfrc_bias)


def observation_args(robot: Robot, views: tuple[np.ndarray, ...], obs: Observation) -> tuple:
    """Arguments of observe_kernel.observe_into that refill ``obs`` (from empty_observation) from
    MjData ``views``."""
    return (*views, robot.observe_index, obs.packed)


def observe(robot: Robot, data: mujoco.MjData, tick: int, *, whole_body: bool = False) -> Observation:
    """Copy what the controller needs out of MjData (call after mj_forward / mj_step), compiled
    (quad.sim.observe_kernel); quad.reference.plain.observe_reference is the same with MuJoCo's
    functions, the reference it is tested against.

    ``whole_body`` keeps the mass matrix, bias forces and full foot Jacobians (for WBIC).
    """
    obs = empty_observation(robot.model.nv, tick)
    observe_kernel.observe_into(*observation_args(robot, mj_views(data), obs))
    return obs if whole_body else dataclasses.replace(obs, M=None, h=None, J_foot_W=None, qvel=None, packed=None)


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) of a rotation matrix (3, 3)."""
    r = R.ravel().tolist()
    return np.array([math.atan2(r[7], r[8]), -math.asin(min(max(r[6], -1.0), 1.0)), math.atan2(r[3], r[0])])


def stand_pose(robot: Robot, data: mujoco.MjData, *, base_height_m: float,
               stand_joint_rad: tuple[float, ...] = (0.0, 0.9, -1.8), iterations: int = 60) -> None:
    """Put the robot level at ``base_height_m`` with each foot under its thigh joint, on the floor.

    Damped least squares on the foot sites, leg joints only, from stand_joint_rad (hip, thigh,
    calf: robot.stand_joint_rad); leaves ``data`` after mj_forward.
    """
    model = robot.model
    qp = robot.free_qpos
    data.qpos[:] = model.qpos0
    data.qpos[qp:qp + 3] = [0.0, 0.0, base_height_m]
    data.qpos[qp + 3:qp + 7] = [1.0, 0.0, 0.0, 0.0]
    data.qpos[robot.qpos_idx.ravel()] = np.tile(list(stand_joint_rad), 4)
    data.qvel[:] = 0.0
    mujoco.mj_kinematics(model, data)
    target = robot.hip_positions(data)
    target[:, 2] = robot.foot_radius_m
    for _ in range(iterations):
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        jac = robot.foot_jacobians(data)
        err = target - robot.foot_positions(data)
        for leg in range(4):
            j = jac[leg][:, robot.dof_idx[leg]]
            step = np.linalg.solve(j.T @ j + 1e-6 * np.eye(3), j.T @ err[leg])
            data.qpos[robot.qpos_idx[leg]] += step
    mujoco.mj_forward(model, data)


def standing_robot(params: Params, *, own_model: bool = True) -> tuple[Robot, mujoco.MjData]:
    """The robot (robot.model: model and fresh data) standing level with its COM at the desired height, at rest.

    The model is compiled once per physics timestep, and the standing pose is solved once per
    (timestep, height): both are deterministic, and a collection worker would otherwise spend
    about 10 ms of every rollout on them. own_model: the caller gets a copy of that model it may
    edit; False: the process's shared model (and its Robot), which nobody may edit (a rollout
    without disturbances: 0.5 ms a rollout less)."""
    sim, r = params.sim, params.robot
    template, qpos = _standing_pose(r.model, r.names, r.stand_joint_rad,
                                    sim.control_tick_s / sim.physics_steps_per_tick,
                                    params.mpc.desired_height_m - r.com_B_m[2])
    robot = Robot(copy.copy(template.model), template.layout) if own_model else template
    data = mujoco.MjData(robot.model)
    data.qpos[:] = qpos
    mujoco.mj_forward(robot.model, data)
    return robot, data


def simulated_robot(params: Params) -> tuple[Robot, mujoco.MjData]:
    """:func:`standing_robot` with sim.disturbance's payload and friction applied to its own copy
    of the model; with them off, the shared model (read-only by contract: nothing here edits it)."""
    return _simulated_robot(params)[:2]


def _simulated_robot(params: Params) -> tuple[Robot, mujoco.MjData, disturbance.PayloadSwitch | None]:
    """:func:`simulated_robot` and the payload's switch (None without a payload), planned before the
    model is edited (it keeps the trunk's own inertial figures)."""
    cfg = params.sim.disturbance
    if disturbance.is_off(cfg):
        return (*standing_robot(params, own_model=False), None)
    robot, data = standing_robot(params)
    switch = disturbance.PayloadSwitch.plan(robot, cfg, tick_s=params.sim.control_tick_s)
    disturbance.edit_model(robot, cfg)
    mujoco.mj_forward(robot.model, data)
    return robot, data, switch


@functools.lru_cache(maxsize=4)
def _standing_pose(model: str, names, stand_joint_rad: tuple[float, ...], timestep_s: float,
                   base_height_m: float) -> tuple[Robot, np.ndarray]:
    robot = robot_of(timestep_s, model, names)
    data = mujoco.MjData(robot.model)
    stand_pose(robot, data, base_height_m=base_height_m, stand_joint_rad=stand_joint_rad)
    qpos = data.qpos.copy()
    qpos.flags.writeable = False
    return robot, qpos


def started_robot(params: Params, seed: int, command_xy) -> tuple[Robot, mujoco.MjData,
                                                                 disturbance.PayloadSwitch | None, np.ndarray]:
    """A rollout's robot as it starts (:func:`_simulated_robot`, with the seeded initial joint noise of
    sim.initial_joint_noise_rad) and its command (2,), checked: two finite numbers (ValueError else)."""
    robot, data, payload = _simulated_robot(params)
    if params.sim.initial_joint_noise_rad > 0:
        rng = np.random.default_rng(seed)
        data.qpos[robot.qpos_idx.ravel()] += rng.normal(0.0, params.sim.initial_joint_noise_rad, 12)
        mujoco.mj_forward(robot.model, data)
    command = np.asarray(command_xy, dtype=float)
    if command.shape != (2,) or not np.all(np.isfinite(command)):
        raise ValueError(f"command_xy: expected two finite numbers (vx, vy), got {command_xy!r}")
    return robot, data, payload, command


def rollout(*, params: Params, q_diag: np.ndarray, command_xy: tuple[float, float], duration_s: float,
            seed: int = 0, q_schedule: Callable[[np.ndarray], np.ndarray] | None = None,
            profile: CommandProfile | None = None, fused: bool = True, interval: bool = True,
            load_schedule: Callable[[np.ndarray, float], np.ndarray] | None = None,
            estimate_load: bool | None = None, oracle_load: bool = False) -> RolloutResult:
    """Simulate one closed-loop rollout. See :class:`RolloutResult` for the arrays returned.

    q_diag (12,) MPC state weights (eq. 6 order); command_xy (vx, vy) world-frame COM velocity,
    m/s; duration_s is rounded to whole gait cycles; seed drives the only randomness
    (sim.initial_joint_noise_rad, zero by default). q_schedule, if given, maps the command (2,)
    to Q (12,) before every MPC solve (then q_diag is only the settling Q). profile, if given,
    sets the command at every tick (quad.sim.profile; command_xy is then only the result's
    ``command``). sim.disturbance (quad.sim.disturbance) edits the model and pushes the trunk.
    fused: a tick's work outside MuJoCo in two compiled calls (quad.sim.loop_kernels); False: the
    kernels they join, one call each (the same bytes: tests/test_rollout.py). interval (with fused):
    the ticks between two MPC solves in one compiled call that steps the physics itself
    (loop_kernels.run_ticks, quad.sim.native_step), returning to Python only at the ticks of a push
    or of a payload put on or taken off; without a native mj_step, with the load estimate (which
    runs in Python every tick) or with interval=False: one tick at a time (the same bytes).

    Load adaptation (quad.sim.load_tracking): estimate_load runs the online payload estimate every
    tick (None: when something adapts to it: a load_schedule, or mpc.adapt_mass); load_schedule, if
    given, maps (command (2,), payload estimate kg) to Q before every MPC solve (instead of
    q_schedule); mpc.adapt_mass gives the MPC's SRBD the estimated mass. oracle_load: both follow
    the true payload instead of the estimate (what a perfect estimator would give).

    estimation.mode = estimator: the controller on sensor records, quad.sim.sensed_rollout (the load
    estimate made there from the records).
    """
    if params.estimation.mode == "estimator":
        from quad.sim.sensed_rollout import sensed_rollout  # it builds on this module

        return sensed_rollout(params=params, q_diag=q_diag, command_xy=command_xy, duration_s=duration_s, seed=seed,
                              q_schedule=q_schedule, profile=profile, load_schedule=load_schedule,
                              estimate_load=estimate_load, oracle_load=oracle_load)
    start = time.perf_counter()
    sim = params.sim
    robot, data, payload, command = started_robot(params, seed, command_xy)
    model = robot.model
    actuators = robot.actuator_idx.ravel()

    if sim.settle_s > 0:
        _settle(params, robot, data, q_diag, actuators)

    controller = LocomotionController(params, q_diag=q_diag, robot=robot)
    n_ticks = rollout_ticks(params, duration_s)
    log = RolloutLog(n_ticks, fall_height_m=sim.fall_height_m, fall_tilt_rad=sim.fall_tilt_rad)
    fell_at = None
    # One observation, one command and one set of outputs, refilled in place every tick (the log
    # copies them); the controller's tick and the observation are bound to them once.
    obs = empty_observation(model.nv)
    buf = TickBuffers.empty(model.nv)
    v_cmd_W = np.array([command[0], command[1], 0.0])
    obs_args = observation_args(robot, mj_views(data), obs)
    observe_kernel.observe_into(*obs_args)
    controller.reset(obs)                      # from the robot as it stands now
    bound = controller.bind(obs, buf, v_cmd_W)
    base_quat = data.qpos[robot.free_qpos + 3:robot.free_qpos + 7]
    before, before_args, after, after_args = _tick_calls(bound, obs_args, log.columns(obs, buf, base_quat),
                                                         data.ctrl, actuators, fused=fused)
    ticks_per_mpc = params.ticks_per_mpc
    # The profile's command at every tick, as Python floats (two scalar stores a tick).
    commands = None if profile is None else profile.sample(np.arange(n_ticks) * sim.control_tick_s).tolist()
    push = disturbance.plan_push(sim.disturbance, seed=seed, tick_s=sim.control_tick_s, n_ticks=n_ticks)
    load = LoadTracking(params, robot, data, controller, payload, n_ticks, estimate=estimate_load,
                        schedule=load_schedule, oracle=oracle_load)

    def between_ticks(tick: int) -> None:      # after a tick's controller and log, before its physics
        if push is not None:
            disturbance.apply_push(push, data, robot.base_body, tick)
        if load.switches:
            payload.switch(model, tick)

    if fused and interval and native_step.MJ_STEP is not None and not load.estimates:
        ticks_run, fell_at = _run_by_interval(params, controller, bound, log, model, data, v_cmd_W, commands,
                                              before_args, after_args, n_ticks, q_schedule, load,
                                              _pause_ticks(push, payload, n_ticks), between_ticks)
        return log.result(params, controller, ticks_run, fell_at, n_ticks * sim.control_tick_s,
                          time.perf_counter() - start, command, load)
    ticks_run = n_ticks
    for tick in range(n_ticks):
        if commands is not None:
            v_cmd_W[0], v_cmd_W[1] = commands[tick]
        before(tick, *before_args)             # observation, then the controller's first half-tick
        if tick % ticks_per_mpc == 0:
            _solve_mpc(tick, v_cmd_W, controller, bound, log, q_schedule, load)
        outcome = after(tick, *after_args)     # second half-tick, torques into ctrl, log row, fall check
        if outcome & loop_kernels.WBIC_FAILED:
            controller.wbic_failures += 1
        if load.estimates:
            load.measure(tick, log.state[tick, VZ])
        if outcome & loop_kernels.FELL:
            ticks_run = tick + 1
            fell_at = tick * sim.control_tick_s
            break
        between_ticks(tick)
        for _ in range(sim.physics_steps_per_tick):
            mujoco.mj_step(model, data)
    return log.result(params, controller, ticks_run, fell_at, n_ticks * sim.control_tick_s,
                      time.perf_counter() - start, command, load)


def _solve_mpc(tick: int, v_cmd_W: np.ndarray, controller: LocomotionController, bound: BoundTick, log: RolloutLog,
               q_schedule, load: LoadTracking) -> None:
    """A tick whose MPC is due (observed and begun): Q from the schedule at the command, the load
    adaptation, the solve, and its log entry (both tick loops of :func:`rollout`)."""
    if q_schedule is not None:
        controller.set_q(q_schedule(v_cmd_W[:2]))
    if load.adapts:
        load.adapt(tick, v_cmd_W[:2])
    bound.solve_mpc(tick)
    log.solved(tick, controller)


def _pause_ticks(push: disturbance.Push | None, payload: disturbance.PayloadSwitch | None, n_ticks: int) -> list[int]:
    """The ticks of the run, ascending, at which the rollout has work in Python between the
    controller and the physics: the push's and the payload switch's event ticks."""
    ticks = set(() if push is None else push.event_ticks) | set(() if payload is None else payload.event_ticks)
    return sorted(t for t in ticks if t < n_ticks)


def _run_by_interval(params: Params, controller: LocomotionController, bound: BoundTick, log: RolloutLog,
                     model: mujoco.MjModel, data: mujoco.MjData, v_cmd_W: np.ndarray, commands: list | None,
                     before_args: tuple, after_args: tuple, n_ticks: int, q_schedule, load: LoadTracking,
                     pause_ticks: list[int], between_ticks: Callable[[int], None]) -> tuple[int, float | None]:
    """The tick loop of :func:`rollout` with the ticks between two MPC solves in one compiled call
    (loop_kernels.run_ticks): the same calls in the same order. The call returns at each of
    ``pause_ticks`` before the physics, runs ``between_ticks(tick)`` and goes on. Returns (ticks
    run, fall time or None)."""
    sim = params.sim
    profile_commands = np.zeros((0, 2)) if commands is None else np.array(commands, dtype=float).reshape(-1, 2)
    run_args = (n_ticks, params.ticks_per_mpc, sim.physics_steps_per_tick, native_step.MJ_STEP, model._address,
                data._address, profile_commands, v_cmd_W, before_args, after_args)
    run_ticks = bind_kernel(loop_kernels.run_ticks, (0, False, -1, *run_args))
    pauses = list(reversed(pause_ticks))       # the next one last
    tick = 0
    if commands is not None:
        v_cmd_W[0], v_cmd_W[1] = commands[0]
    loop_kernels.observe_begin(0, *before_args)
    while True:                                # at a tick whose MPC is due, observed and begun
        _solve_mpc(tick, v_cmd_W, controller, bound, log, q_schedule, load)
        tick, stop = _run_to_next_solve(run_ticks, run_args, tick, pauses, between_ticks, controller)
        if stop == loop_kernels.FELL:
            return tick + 1, tick * sim.control_tick_s
        if tick == n_ticks:
            return n_ticks, None


def _run_to_next_solve(run_ticks: Callable, run_args: tuple, tick: int, pauses: list[int],
                       between_ticks: Callable[[int], None], controller: LocomotionController) -> tuple[int, int]:
    """run_ticks from ``tick`` to the next MPC solve, the end or a fall, resuming after each pause
    tick it reaches (``pauses``: descending, popped as reached) once ``between_ticks`` has run there.
    Returns run_ticks' (tick, stop) of the call that did not pause."""
    recorded = False
    while True:
        tick, failures, stop = run_ticks(tick, recorded, pauses[-1] if pauses else -1, *run_args)
        controller.wbic_failures += failures
        if stop != loop_kernels.PAUSED:
            return tick, stop
        between_ticks(pauses.pop())
        recorded = True


def _tick_calls(bound: BoundTick, obs_args: tuple, log_columns: tuple, ctrl: np.ndarray, actuators: np.ndarray, *,
                fused: bool) -> tuple[Callable, tuple, Callable, tuple]:
    """(before, before_args, after, after_args): ``before(tick, *before_args)`` observes and runs
    the controller's first half-tick; ``after(tick, *after_args)`` its second, writes the torques
    into ctrl and the log row, and returns loop_kernels' WBIC_FAILED | FELL bits. fused: the two
    compiled kernels of quad.sim.loop_kernels (through their bound entry points); else the
    kernels they join, one call each."""
    if bound.copies_observation or bound.begin_args[0] is not obs_args[-1]:
        raise ValueError("_tick_calls: the controller must be bound to the observation record that obs_args fill")
    arrays, (obs_record, buf_record, quat, *fall) = log_columns[:12], log_columns[12:]
    if bound.end_args[1] is not obs_record or bound.end_args[2] is not buf_record:
        raise ValueError("_tick_calls: the log must copy the records the controller is bound to")
    after_args = (*bound.end_args, ctrl, actuators, *arrays, quat, *fall)
    if fused:
        before_args = (*obs_args, *bound.begin_args[1:])   # begin_args[0] is the observation record
        return (bind_kernel(loop_kernels.observe_begin, (0, *before_args)), before_args,
                bind_kernel(loop_kernels.end_record, (0, *after_args)), after_args)

    def before(tick, *_):
        observe_kernel.observe_into(*obs_args)
        tick_kernel.begin_tick(tick, *bound.begin_args)

    def after(tick, *_):
        failed = 0 if tick_kernel.end_tick(*bound.end_args) else loop_kernels.WBIC_FAILED
        ctrl[actuators] = bound.buf.tau_Nm
        fell = loop_kernels.record_row(tick, *log_columns)
        return failed | (loop_kernels.FELL if fell else 0)

    return before, (), after, ()


def _settle(params: Params, robot: Robot, data: mujoco.MjData, q_diag: np.ndarray, actuators: np.ndarray) -> None:
    """Stand on all four feet under the same MPC for sim.settle_s, then zero the clock."""
    standing = dataclasses.replace(params, gait=dataclasses.replace(params.gait, kind="stand"))
    controller = LocomotionController(standing, q_diag=q_diag, robot=robot)
    n = round(params.sim.settle_s / params.sim.control_tick_s)
    for tick in range(n):
        out = controller.step(observe(robot, data, tick, whole_body=params.control.stance == "wbic"), np.zeros(2))
        data.ctrl[actuators] = out.tau_Nm
        for _ in range(params.sim.physics_steps_per_tick):
            mujoco.mj_step(robot.model, data)
