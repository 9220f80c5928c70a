"""Compiled control tick: the per-tick work of :class:`quad.control.locomotion.LocomotionController`
in two calls, one before and one after the (every ``ticks_per_mpc``-th) MPC solve.

:func:`begin_tick` gives the body state, its reference and the gait's contacts and updates the
lift-off points; :func:`end_tick` runs the leg control of :func:`quad.control.kernels.leg_control`
and, for control.stance = wbic, :func:`quad.control.wbic.kernel.wbic`, then advances the
desired xy position; :func:`mpc_problem` builds the MPC's inputs at a solve. Inside one compiled
call these cost no Python dispatch; the pure numpy functions of body_state, swing.py and quad/reference/stance.py,
and the oracles of quad.reference (locomotion.mpc_problem_reference, reference_leg_control,
wbic.Wbic.solve_reference) are what they are tested against.

Every kernel takes the packed records of quad.control.layout and quad.control.gains as (1,)
structured arrays and reads their fields by name: ``obs`` (OBSERVATION), ``buf`` (TICK),
``mem`` (MEMORY: the controller's state), ``lg`` (LEG_GAINS), ``wg`` (WBIC_GAINS).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quad.control.gait import phase_ticks
from quad.control.kernels import leg_control
from quad.control.swing import foothold_coordinate, raibert_offset
from quad.control.wbic.kernel import wbic


@njit(cache=True)
def begin_tick(tick, obs, buf, mem, lg, v_cmd_W):
    """Into buf: the body state (12,) eq. 6 order (COM position and velocity), its reference
    (12,), com_W (3,) the COM offset from the trunk origin, the gait's contact (4,) and
    since_touchdown (4,) ticks; mem.liftoff_W (4, 3) takes the feet that lift off now,
    mem.was_contact (4,) becomes contact. v_cmd_W (3,) commanded COM velocity."""
    o, b, m, g = obs[0], buf[0], mem[0], lg[0]
    R_WB, w, com_B, x, ref = o.R_WB, o.w_W, g.com_B_m, b.state, b.reference
    c = b.com_W
    for i in range(3):
        c[i] = R_WB[i, 0] * com_B[0] + R_WB[i, 1] * com_B[1] + R_WB[i, 2] * com_B[2]
    w_cross_c = (w[1] * c[2] - w[2] * c[1], w[2] * c[0] - w[0] * c[2], w[0] * c[1] - w[1] * c[0])
    for i in range(3):
        x[i] = o.rpy[i]
        x[3 + i] = o.p_base_W[i] + c[i]
        x[6 + i] = w[i]
        x[9 + i] = o.v_base_W[i] + w_cross_c[i]
    ref[:] = 0.0
    ref[2] = m.yaw_des_rad
    ref[3], ref[4], ref[5] = m.p_xy_des_W[0], m.p_xy_des_W[1], g.desired_height_m
    ref[9], ref[10] = v_cmd_W[0], v_cmd_W[1]
    for leg in range(4):
        since = phase_ticks(tick, g.offset_ticks[leg], g.cycle_ticks)
        b.since_touchdown[leg] = since
        b.contact[leg] = since < g.stance_ticks
        if m.was_contact[leg] and not b.contact[leg]:
            for a in range(3):
                m.liftoff_W[leg, a] = o.p_foot_W[leg, a]
        m.was_contact[leg] = b.contact[leg]


@njit(cache=True)
def end_tick(use_wbic, obs, buf, mem, lg, wg, v_cmd_W):
    """Joint torques (12,) and the ground forces in use (4, 3) for one tick into buf; the MPC's
    forces (mem.forces_W) masked by the contacts (4, 3), swing targets, footholds, planned joint
    velocities and (use_wbic) the accelerations (nv,) too. Advances mem.p_xy_des_W by the
    command. Returns whether the WBIC relaxation QP converged (True without WBIC)."""
    o, b, m, g = obs[0], buf[0], mem[0], lg[0]
    for leg in range(4):
        for a in range(3):
            b.forces_mpc_W[leg, a] = m.forces_W[leg, a] * b.contact[leg]
    leg_control(o, b, m.liftoff_W, g, v_cmd_W)
    ok = True
    if use_wbic:
        x, clamp = b.state, g.position_error_clamp_m
        p_com_des_W = b.reference[3:6].copy()
        for a in range(2):
            p_com_des_W[a] = min(max(p_com_des_W[a], x[3 + a] - clamp), x[3 + a] + clamp)
        ok, _ = wbic(o, b, p_com_des_W, wg[0])
    else:
        b.forces_W[:] = b.forces_mpc_W
        b.qdd[:] = 0.0
    for a in range(2):
        m.p_xy_des_W[a] = m.p_xy_des_W[a] + v_cmd_W[a] * g.control_tick_s
    return ok


@njit(cache=True)
def mpc_problem(tick, obs, buf, mem, lg, v_cmd_W, ticks_per_mpc, step_s, gravity_mps2, out_x0, out_x_ref, out_r_W,
                out_contacts):
    """The MPC's inputs at ``tick`` from buf's state and reference (the plain version:
    quad.reference.locomotion.mpc_problem_reference).

    x0 (13,) the state with gravity; x_ref (N, 12) references of x(1)..x(N), xy integrated from
    the commanded velocity, starting within ``position_error_clamp_m`` of the robot; contacts
    (N, 4) of the gait at the start of each MPC step; r_W (N, 4, 3) moment arms from the planned
    COM: planted feet where they are, the others at their Raibert footholds (hip carried forward
    at the command to the touchdown, ground height of the foot's last contact).
    """
    o, b, m, g = obs[0], buf[0], mem[0], lg[0]
    x, ref, p_foot_W = b.state, b.reference, o.p_foot_W
    offset_ticks, cycle_ticks, stance_ticks, tick_s = g.offset_ticks, g.cycle_ticks, g.stance_ticks, g.control_tick_s
    clamp = g.position_error_clamp_m
    n = out_x_ref.shape[0]
    stance_s = stance_ticks * tick_s
    off = (raibert_offset(x[9], v_cmd_W[0], stance_s, g.raibert_gain_s, g.foothold_max_offset_m),
           raibert_offset(x[10], v_cmd_W[1], stance_s, g.raibert_gain_s, g.foothold_max_offset_m))
    ground_z = np.empty(4)
    for leg in range(4):
        in_contact_now = phase_ticks(tick, offset_ticks[leg], cycle_ticks) < stance_ticks
        ground_z[leg] = p_foot_W[leg, 2] if in_contact_now else m.liftoff_W[leg, 2]
    xy_start = (min(max(ref[3], x[3] - clamp), x[3] + clamp), min(max(ref[4], x[4] - clamp), x[4] + clamp))
    for k in range(n):
        tick_k = tick + ticks_per_mpc * k
        t_k = step_s * k
        for leg in range(4):
            since = phase_ticks(tick_k, offset_ticks[leg], cycle_ticks)
            contact = since < stance_ticks
            out_contacts[k, leg] = contact
            touchdown = tick_k - since
            for a in range(3):
                p_com = (x[3 + a] if a < 2 else x[5]) + t_k * v_cmd_W[a]
                if contact and touchdown <= tick:
                    p = p_foot_W[leg, a]
                elif a < 2:
                    p = foothold_coordinate(o.p_hip_W[leg, a], v_cmd_W[a], (touchdown - tick) * tick_s, off[a])
                else:
                    p = ground_z[leg]
                out_r_W[k, leg, a] = p - p_com
        out_x_ref[k, :] = ref
        for a in range(2):
            out_x_ref[k, 3 + a] = xy_start[a] + step_s * (k + 1) * v_cmd_W[a]
    out_x0[:12] = x
    out_x0[12] = gravity_mps2
