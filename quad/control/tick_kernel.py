"""Compiled control tick: the per-tick work of :class:`quad.control.locomotion.LocomotionController`
in two calls, one before and one after the (every ``ticks_per_mpc``-th) MPC solve.

:func:`begin_tick` gives the body state, its reference and the gait's contacts and updates the
lift-off points; :func:`end_tick` runs the leg control of :func:`quad.control.kernels.leg_control`
and, for control.stance = wbic, :func:`quad.control.wbic_kernel.wbic`, then advances the
desired xy position; :func:`mpc_problem` builds the MPC's inputs at a solve. Inside one compiled
call these cost no Python dispatch; the pure numpy functions of body_state, swing.py, stance.py,
wbic.py and LocomotionController.mpc_problem_reference stay the references they are tested
against.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quad.control.kernels import leg_control
from quad.control.layout import observation_views, tick_views
from quad.control.wbic_kernel import wbic


@njit(cache=True)
def begin_tick(tick, rpy, R_WB, p_base_W, v_base_W, w_W, p_foot_W, com_B, v_cmd_W, p_xy_des_W, yaw_des_rad,
               desired_height_m, offset_ticks, cycle_ticks, stance_ticks, liftoff_W, was_contact,
               out_x, out_ref, out_com_W, out_contact, out_since_touchdown):
    """Body state x (12,) eq. 6 order (COM position and velocity), reference (12,), com_W (3,) the
    COM offset from the trunk origin; contact (4,) bool and since_touchdown (4,) ticks of the gait;
    liftoff_W (4, 3) takes the feet that lift off now, was_contact (4,) becomes contact."""
    for i in range(3):
        out_com_W[i] = R_WB[i, 0] * com_B[0] + R_WB[i, 1] * com_B[1] + R_WB[i, 2] * com_B[2]
    c, w = out_com_W, w_W
    w_cross_c = (w[1] * c[2] - w[2] * c[1], w[2] * c[0] - w[0] * c[2], w[0] * c[1] - w[1] * c[0])
    for i in range(3):
        out_x[i] = rpy[i]
        out_x[3 + i] = p_base_W[i] + c[i]
        out_x[6 + i] = w[i]
        out_x[9 + i] = v_base_W[i] + w_cross_c[i]
    out_ref[:] = 0.0
    out_ref[2] = yaw_des_rad
    out_ref[3], out_ref[4], out_ref[5] = p_xy_des_W[0], p_xy_des_W[1], desired_height_m
    out_ref[9], out_ref[10] = v_cmd_W[0], v_cmd_W[1]
    for leg in range(4):
        since = (tick - offset_ticks[leg]) % cycle_ticks
        out_since_touchdown[leg] = since
        out_contact[leg] = since < stance_ticks
        if was_contact[leg] and not out_contact[leg]:
            for a in range(3):
                liftoff_W[leg, a] = p_foot_W[leg, a]
        was_contact[leg] = out_contact[leg]


@njit(cache=True)
def end_tick(use_wbic, x, ref, com_W, contact, since_touchdown, plan_forces_W, v_cmd_W, p_xy_des_W,
             R_WB, w_W, q, qd, p_foot_W, v_foot_W, p_hip_W, J_leg_W, J_base_W, tau_bias, M, h, J_foot_W, qvel,
             liftoff_W, cycle_ticks, stance_ticks, tick_s, raibert_gain_s, foothold_max_offset_m, apex_m, kp_B, kd_B,
             kd_stance, damping, torque_limit, position_error_clamp_m,
             kp_ori, kd_ori, kp_pos, kd_pos, kp_swing, kd_swing, w_floating, w_reaction, kp_joint, kd_joint,
             pinv_damping, mu, fz_min, fz_max, max_qp_iter,
             out_tau, out_forces_W, out_forces_mpc_W, out_p_des_W, out_v_des_W, out_foothold_W, out_qd_plan, out_qdd):
    """Joint torques (12,) and the ground forces in use (4, 3) for one tick; the MPC's forces masked
    by the contacts (4, 3), swing targets, footholds, planned joint velocities and (wbic) the
    accelerations (nv,) into the outs. Advances p_xy_des_W by the command. Returns whether the
    WBIC relaxation QP converged (True without WBIC)."""
    for leg in range(4):
        for a in range(3):
            out_forces_mpc_W[leg, a] = plan_forces_W[leg, a] * contact[leg]
    leg_control(contact, p_foot_W, v_foot_W, p_hip_W, liftoff_W, since_touchdown, x[9:12], v_cmd_W, R_WB,
                out_forces_mpc_W, J_leg_W, J_base_W, qd, tau_bias, cycle_ticks, stance_ticks, tick_s,
                raibert_gain_s, foothold_max_offset_m, apex_m, kp_B, kd_B, kd_stance, damping, torque_limit,
                out_tau, out_p_des_W, out_v_des_W, out_foothold_W, out_qd_plan)
    ok = True
    if use_wbic:
        p_com_des_W = ref[3:6].copy()
        for a in range(2):
            p_com_des_W[a] = min(max(p_com_des_W[a], x[3 + a] - position_error_clamp_m),
                                 x[3 + a] + position_error_clamp_m)
        ok, _ = wbic(M, h, J_foot_W, qvel, R_WB, x[3:6], x[9:12], com_W, w_W, contact, out_forces_mpc_W, ref[0:3],
                     p_com_des_W, ref[9:12], p_foot_W, v_foot_W, out_p_des_W, out_v_des_W, q, out_qd_plan,
                     kp_ori, kd_ori, kp_pos, kd_pos, kp_swing, kd_swing, w_floating, w_reaction, kp_joint, kd_joint,
                     pinv_damping, mu, fz_min, fz_max, damping, torque_limit, max_qp_iter,
                     out_tau, out_forces_W, out_qdd)
    else:
        out_forces_W[:] = out_forces_mpc_W
        out_qdd[:] = 0.0
    for a in range(2):
        p_xy_des_W[a] = p_xy_des_W[a] + v_cmd_W[a] * tick_s
    return ok


@njit(cache=True)
def mpc_problem(tick, x, v_cmd_W, ref, p_foot_W, p_hip_W, liftoff_W, offset_ticks, cycle_ticks, stance_ticks,
                ticks_per_mpc, tick_s, step_s, stance_s, raibert_gain_s, foothold_max_offset_m,
                position_error_clamp_m, gravity_mps2, out_x0, out_x_ref, out_r_W, out_contacts):
    """The MPC's inputs at ``tick`` (the plain version: LocomotionController.mpc_problem_reference).

    x0 (13,) the state with gravity; x_ref (N, 12) references of x(1)..x(N), xy integrated from
    the commanded velocity, starting within ``position_error_clamp_m`` of the robot; contacts
    (N, 4) of the gait at the start of each MPC step; r_W (N, 4, 3) moment arms from the planned
    COM: planted feet where they are, the others at their Raibert footholds (hip carried forward
    at the command to the touchdown, ground height of the foot's last contact).
    """
    n = out_x_ref.shape[0]
    off = np.empty(2)
    for a in range(2):
        o = v_cmd_W[a] * (stance_s / 2.0) + raibert_gain_s * (x[9 + a] - v_cmd_W[a])
        off[a] = min(max(o, -foothold_max_offset_m), foothold_max_offset_m)
    ground_z = np.empty(4)
    for leg in range(4):
        in_contact_now = (tick - offset_ticks[leg]) % cycle_ticks < stance_ticks
        ground_z[leg] = p_foot_W[leg, 2] if in_contact_now else liftoff_W[leg, 2]
    xy_start = np.empty(2)
    for a in range(2):
        xy_start[a] = min(max(ref[3 + a], x[3 + a] - position_error_clamp_m), x[3 + a] + position_error_clamp_m)
    for k in range(n):
        tick_k = tick + ticks_per_mpc * k
        t_k = step_s * k
        for leg in range(4):
            since = (tick_k - offset_ticks[leg]) % cycle_ticks
            contact = since < stance_ticks
            out_contacts[k, leg] = contact
            touchdown = tick_k - since
            for a in range(3):
                p_com = (x[3 + a] if a < 2 else x[5]) + t_k * v_cmd_W[a]
                if contact and touchdown <= tick:
                    p = p_foot_W[leg, a]
                elif a < 2:
                    p = p_hip_W[leg, a] + v_cmd_W[a] * ((touchdown - tick) * tick_s) + off[a]
                else:
                    p = ground_z[leg]
                out_r_W[k, leg, a] = p - p_com
        out_x_ref[k, :] = ref
        for a in range(2):
            out_x_ref[k, 3 + a] = xy_start[a] + step_s * (k + 1) * v_cmd_W[a]
    out_x0[:12] = x
    out_x0[12] = gravity_mps2


# Scalar gains of end_tick_packed, in this order (one float64 array: one argument instead of 18).
END_TICK_GAINS = ("tick_s", "raibert_gain_s", "foothold_max_offset_m", "apex_m", "kd_stance", "damping",
                  "position_error_clamp_m", "kp_ori", "kd_ori", "kp_pos", "kd_pos", "kp_swing", "kd_swing",
                  "w_reaction", "pinv_damping", "mu", "fz_min", "fz_max")


@njit(cache=True)
def begin_tick_packed(tick, obs_flat, buf_flat, nv, contact, since_touchdown, com_B, v_cmd_W, p_xy_des_W,
                      yaw_des_rad, desired_height_m, offset_ticks, cycle_ticks, stance_ticks, liftoff_W, was_contact):
    """:func:`begin_tick` on an observation's and a TickBuffers' buffers (quad.control.layout)."""
    (rpy, R_WB, p_base_W, v_base_W, w_W, _q, _qd, p_foot_W, _v_foot_W, _J_leg_W, _J_base_W, _qvel_base, _p_hip_W,
     _tau_bias, _M, _h, _J_foot_W, _qvel) = observation_views(obs_flat, nv)
    (x, ref, com_W, _tau, _forces_W, _forces_mpc_W, _p_des_W, _v_des_W, _foothold_W, _qd_plan,
     _qdd) = tick_views(buf_flat, nv)
    begin_tick(tick, rpy, R_WB, p_base_W, v_base_W, w_W, p_foot_W, com_B, v_cmd_W, p_xy_des_W, yaw_des_rad,
               desired_height_m, offset_ticks, cycle_ticks, stance_ticks, liftoff_W, was_contact, x, ref, com_W,
               contact, since_touchdown)


@njit(cache=True)
def end_tick_packed(use_wbic, obs_flat, buf_flat, nv, contact, since_touchdown, plan_forces_W, v_cmd_W, p_xy_des_W,
                    liftoff_W, cycle_ticks, stance_ticks, max_qp_iter, gains, kp_B, kd_B, torque_limit, w_floating,
                    kp_joint, kd_joint):
    """:func:`end_tick` on an observation's and a TickBuffers' buffers (quad.control.layout), the
    scalar gains in one array (END_TICK_GAINS order)."""
    (_rpy, R_WB, _p_base_W, _v_base_W, w_W, q, qd, p_foot_W, v_foot_W, J_leg_W, J_base_W, _qvel_base, p_hip_W,
     tau_bias, M, h, J_foot_W, qvel) = observation_views(obs_flat, nv)
    (x, ref, com_W, tau, forces_W, forces_mpc_W, p_des_W, v_des_W, foothold_W, qd_plan,
     qdd) = tick_views(buf_flat, nv)
    g = gains
    return end_tick(use_wbic, x, ref, com_W, contact, since_touchdown, plan_forces_W, v_cmd_W, p_xy_des_W, R_WB, w_W,
                    q, qd, p_foot_W, v_foot_W, p_hip_W, J_leg_W, J_base_W, tau_bias, M, h, J_foot_W, qvel, liftoff_W,
                    cycle_ticks, stance_ticks, g[0], g[1], g[2], g[3], kp_B, kd_B, g[4], g[5], torque_limit, g[6],
                    g[7], g[8], g[9], g[10], g[11], g[12], w_floating, g[13], kp_joint, kd_joint, g[14], g[15], g[16],
                    g[17], max_qp_iter, tau, forces_W, forces_mpc_W, p_des_W, v_des_W, foothold_W, qd_plan, qdd)
