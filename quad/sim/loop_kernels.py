"""The rollout's per-tick work outside MuJoCo in two compiled calls, one before and one after the MPC.

:func:`observe_begin` is the observation (quad.sim.observe_kernel.observe_into) followed by the
controller's first half-tick (quad.control.tick_kernel.begin_tick); :func:`end_record` is its
second half (tick_kernel.end_tick), the torques written into MjData's ctrl, and row ``i`` of the
rollout's log with the fall check (:func:`record_row`). Each is exactly the calls it joins, in the
same order, so a rollout is the same bit for bit whichever way it is run
(quad.sim.rollout.rollout(fused=False) runs them one by one, the way the tests compare).
:func:`run_ticks` runs them, and the physics, for every tick between two MPC solves, pausing
before the physics of a tick where Python has work (a push, a payload put on or taken off).
"""

from __future__ import annotations

import math

from numba import njit

from quad.control.tick_kernel import begin_tick, end_tick
from quad.sim.observe_kernel import observe_into

WBIC_FAILED, FELL = 1, 2     # bits of end_record's result
PAUSED = 4                   # run_ticks stopped at its pause tick, before the physics


@njit(cache=True)
def observe_begin(tick, qpos, qvel, xmat, xpos, site_xpos, cdof, subtree_com, M_csr, qfrc_bias, index, obs, buf, mem,
                  lg, v_cmd_W):
    """observe_into(qpos .. index, obs), then begin_tick(tick, obs, buf, mem, lg, v_cmd_W)."""
    observe_into(qpos, qvel, xmat, xpos, site_xpos, cdof, subtree_com, M_csr, qfrc_bias, index, obs)
    begin_tick(tick, obs, buf, mem, lg, v_cmd_W)


@njit(cache=True)
def end_record(i, use_wbic, obs, buf, mem, lg, wg, v_cmd_W, ctrl, actuators, state, reference, forces, contact, tau,
               forces_mpc, foothold, base_pos, base_quat, q, qd, p_foot, quat, fall_height_m, fall_tilt_rad):
    """end_tick(use_wbic, obs, buf, mem, lg, wg, v_cmd_W); ctrl[actuators[j]] = tau_Nm[j] (12,); then
    record_row(i, ...). Returns WBIC_FAILED | FELL bits."""
    ok = end_tick(use_wbic, obs, buf, mem, lg, wg, v_cmd_W)
    tau_Nm = buf[0].tau_Nm
    for j in range(actuators.size):
        ctrl[actuators[j]] = tau_Nm[j]
    fell = record_row(i, state, reference, forces, contact, tau, forces_mpc, foothold, base_pos, base_quat, q, qd,
                      p_foot, obs, buf, quat, fall_height_m, fall_tilt_rad)
    return (0 if ok else WBIC_FAILED) | (FELL if fell else 0)


@njit(cache=True)
def run_ticks(tick, recorded, pause_at, n_ticks, ticks_per_mpc, physics_steps, mj_step, model_address, data_address,
              commands, v_cmd_W, before_args, after_args):
    """The ticks from ``tick`` to the next MPC solve, in one call (quad.sim.rollout). ``tick`` has
    been observed and begun (observe_begin) and its MPC solved if due; ``recorded``: its
    end_record has run too (the call resumes after a pause). Each tick: end_record(tick,
    *after_args); stop on a fall; at ``pause_at`` (a tick, or -1: none) return before the physics,
    so that the caller can push the trunk or edit the model there, as the tick-by-tick loop does;
    ``physics_steps`` calls of ``mj_step(model_address, data_address)`` (quad.sim.native_step); the
    next tick's command from ``commands`` (n_ticks, 2) (none: zero rows) into v_cmd_W[:2];
    observe_begin(next, *before_args); stop at the end of the run or at a tick whose MPC is due
    (tick % ticks_per_mpc == 0).
    Returns (tick, WBIC failures, stop): stop is FELL (the tick that fell), PAUSED (the tick
    recorded, its physics not yet run) or 0 (the next tick to run, or n_ticks)."""
    failures = 0
    while True:
        if not recorded:
            outcome = end_record(tick, *after_args)
            if outcome & WBIC_FAILED:
                failures += 1
            if outcome & FELL:
                return tick, failures, FELL
            if tick == pause_at:
                return tick, failures, PAUSED
        recorded = False
        for _ in range(physics_steps):
            mj_step(model_address, data_address)
        tick += 1
        if tick == n_ticks:
            return tick, failures, 0
        if commands.shape[0] > 0:
            v_cmd_W[0] = commands[tick, 0]
            v_cmd_W[1] = commands[tick, 1]
        observe_begin(tick, *before_args)
        if tick % ticks_per_mpc == 0:
            return tick, failures, 0


@njit(cache=True)
def record_row(i, state, reference, forces, contact, tau, forces_mpc, foothold, base_pos, base_quat, q, qd, p_foot,
               obs, buf, quat, fall_height_m, fall_tilt_rad):
    """Row i of each log array from this tick's observation and outputs (their records,
    quad.control.layout), in one compiled call; returns whether the robot has fallen (trunk
    origin below ``fall_height_m``, |roll| or |pitch| above ``fall_tilt_rad``, or a non-finite value)."""
    o, b = obs[0], buf[0]
    x, p = b.state, o.p_base_W
    state[i], reference[i], forces[i], tau[i], forces_mpc[i] = x, b.reference, b.forces_W, b.tau_Nm, b.forces_mpc_W
    foothold[i], base_pos[i], base_quat[i], q[i], qd[i], p_foot[i] = b.foothold_W, p, quat, o.q, o.qd, o.p_foot_W
    for leg in range(4):
        contact[i, leg] = b.contact[leg] != 0
    return has_fallen(x[0], x[1], x[2], p[2], fall_height_m, fall_tilt_rad)


@njit(cache=True)
def has_fallen(roll, pitch, yaw, height, fall_height_m, fall_tilt_rad):
    """The fall test: trunk origin below ``fall_height_m``, |roll| or |pitch| above ``fall_tilt_rad``,
    or a non-finite value (of the state a rollout judges: quad.sim.sensed_rollout's true one too)."""
    return (height < fall_height_m or abs(roll) > fall_tilt_rad or abs(pitch) > fall_tilt_rad
            or not math.isfinite(roll + pitch + yaw + height))
