"""A closed-loop rollout with the controller behind the sensor boundary (``estimation.mode:
estimator``): the simulator gives the controller LowState records only (quad.sim.sensors), late by
latency.sensor_ms; the controller (quad.estimation.sensed) estimates the state and computes the
torques from its own model; they reach the motors latency.motor_ms later, within the motors'
torque-speed line.

The log holds the truth: ``state`` (and with it every error norm) is the true body state, the
reference the controller's; ``estimated_state`` beside it is the controller's view, and
``estimate_base_pos_W`` / ``estimate_base_vel_W`` the filter's base estimate beside the true
``base_pos_W`` / ``base_vel_W``. A fall is judged on the true state.

One tick at a time in Python (the fused interval loop of quad.sim.rollout serves the truth path).
Not yet here: sim.settle_s (check_params refuses it under the estimator).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import mujoco
import numpy as np

from quad.config import Params
from quad.control.locomotion import body_state, empty_observation
from quad.estimation.sensed import SensedController
from quad.sim import disturbance, loop_kernels, observe_kernel
from quad.sim.load_tracking import LoadTracking
from quad.sim.profile import CommandProfile
from quad.sim.rollout import mj_views, observation_args, rollout_ticks, started_robot
from quad.sim.rollout_log import RolloutLog, RolloutResult
from quad.sim.sensors import DelayLine, Sensors, torque_speed_limited


def sensed_rollout(*, params: Params, q_diag: np.ndarray, command_xy: tuple[float, float], duration_s: float,
                   seed: int = 0, q_schedule: Callable[[np.ndarray], np.ndarray] | None = None,
                   profile: CommandProfile | None = None,
                   load_schedule: Callable[[np.ndarray, float], np.ndarray] | None = None,
                   estimate_load: bool | None = None, oracle_load: bool = False) -> RolloutResult:
    """quad.sim.rollout.rollout's arguments and result (see there) with the controller on sensor
    records. Load adaptation as there (quad.sim.load_tracking), the estimate made on the controller's
    side from the records (SensedController.measure_load: the foot sensors, the IMU)."""
    start = time.perf_counter()
    sim = params.sim
    if sim.settle_s > 0:
        raise ValueError("sim.settle_s: settling is not yet run under estimation.mode = estimator (set it to 0)")
    robot, data, payload, command = started_robot(params, seed, command_xy)
    model = robot.model
    actuators = robot.actuator_idx.ravel()
    sensor_ticks, motor_ticks = params.latency_ticks()
    sensors = Sensors(params, robot, data, seed=seed)
    sensed = SensedController(params, q_diag=q_diag)
    controller = sensed.controller
    n_ticks = rollout_ticks(params, duration_s)
    log = RolloutLog(n_ticks, fall_height_m=sim.fall_height_m, fall_tilt_rad=sim.fall_tilt_rad)
    extra = {name: np.zeros(shape) for name, shape in (("estimated_state", (n_ticks, 12)),
                                                        ("base_vel_W", (n_ticks, 3)),
                                                        ("estimate_base_pos_W", (n_ticks, 3)),
                                                        ("estimate_base_vel_W", (n_ticks, 3)))}
    truth = empty_observation(model.nv)
    truth_args = observation_args(robot, mj_views(data), truth)
    sensor_line, motor_line = DelayLine(sensor_ticks), DelayLine(motor_ticks)
    record = sensors.read(0)
    received = sensor_line.push(record)
    sensed.start(received)
    columns = log.columns(truth, sensed.buf, data.qpos[robot.free_qpos + 3:robot.free_qpos + 7])
    com_B = np.asarray(params.robot.com_B_m)
    tau_max = np.asarray(robot.torque_limit_Nm, dtype=float)
    no_load = np.tile(np.asarray(params.sensors.motor_no_load_speed_radps, dtype=float), 4)
    commands = None if profile is None else profile.sample(np.arange(n_ticks) * sim.control_tick_s)
    load = LoadTracking(params, robot, data, controller, payload, n_ticks, estimate=estimate_load,
                        schedule=load_schedule, oracle=oracle_load)    # its estimate_kg written here
    push = disturbance.plan_push(sim.disturbance, seed=seed, tick_s=sim.control_tick_s, n_ticks=n_ticks)
    fell_at, ticks_run = None, n_ticks
    for tick in range(n_ticks):
        v_cmd = command if commands is None else commands[tick]
        if tick > 0:                           # tick 0's record started the filter
            record = sensors.read(tick, record)
            received = sensor_line.push(record)
        solve = tick % params.ticks_per_mpc == 0
        if solve and q_schedule is not None:
            controller.set_q(q_schedule(np.asarray(v_cmd[:2], dtype=float)))
        if solve and load.adapts:
            load.adapt(tick, np.asarray(v_cmd[:2], dtype=float))
        new_record = sensed.is_new(received)   # each record is fused and measured once
        tau = sensed.tick(received, tick, v_cmd)
        if load.estimates:                     # tick 0's record started the filter: not measured (as load_tracking)
            previous = load.estimate_kg[tick - 1] if tick > 0 else 0.0
            load.estimate_kg[tick] = sensed.measure_load(received) if new_record else previous
        if solve:
            log.solved(tick, controller)
        applied = torque_speed_limited(motor_line.push(tau), data.qvel[robot.dof_idx.ravel()], tau_max, no_load)
        data.ctrl[actuators] = applied
        observe_kernel.observe_into(*truth_args)
        loop_kernels.record_row(tick, *columns)
        x_true = body_state(truth, com_B)
        extra["estimated_state"][tick] = log.state[tick]
        log.state[tick] = x_true
        log.tau[tick] = applied
        est = sensed.estimate[0]["x"]
        extra["estimate_base_pos_W"][tick], extra["estimate_base_vel_W"][tick] = est[0:3], est[3:6]
        extra["base_vel_W"][tick] = truth.v_base_W
        if loop_kernels.has_fallen(x_true[0], x_true[1], x_true[2], truth.p_base_W[2], sim.fall_height_m,
                                   sim.fall_tilt_rad):
            ticks_run, fell_at = tick + 1, tick * sim.control_tick_s
            break
        if push is not None:
            disturbance.apply_push(push, data, robot.base_body, tick)
        if payload is not None:
            payload.switch(model, tick)
        for _ in range(sim.physics_steps_per_tick):
            mujoco.mj_step(model, data)
    result = log.result(params, controller, ticks_run, fell_at, n_ticks * sim.control_tick_s,
                        time.perf_counter() - start, command, load)
    return dataclasses.replace(result, **{name: value[:ticks_run] for name, value in extra.items()})
