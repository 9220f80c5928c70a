"""Compiled per-tick leg control: the fast path of swing.py + stance.py.

One call per control tick does, for the four legs, what these pure functions do
one numpy operation at a time: :func:`quad.control.swing.footholds`,
:func:`~quad.control.swing.trajectory`, :func:`~quad.control.swing.pd_force`,
:func:`~quad.control.stance.jtf_foot_forces`, :func:`~quad.control.stance.joint_torques`
and :func:`~quad.control.stance.planned_joint_velocity`, plus the damping and
bias feed-forward and the torque clamp. Those functions stay the reference:
tests check this kernel against them. (A numpy version of the tick costs about
100 us in small-array overhead; this one a few us.)

numba compiles it on first use and caches the machine code beside this file.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _smoothstep(s: float) -> tuple[float, float]:
    """(b, db/ds) of b = 3 s^2 - 2 s^3."""
    return s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s)


@njit(cache=True)
def leg_control(contact, p_foot_W, v_foot_W, p_hip_W, liftoff_W, since_touchdown, v_W, v_cmd_W, R_WB,
                forces_W, J_leg_W, J_base_W, qd_measured, tau_bias, cycle_ticks, stance_ticks, tick_s,
                raibert_gain_s, foothold_max_offset_m, apex_m, kp_B, kd_B, kd_stance, damping, torque_limit,
                out_tau, out_p_des_W, out_v_des_W, out_foothold_W, out_qd_plan):
    """Joint torques (12,) into ``out_tau``; foot targets (position, velocity) and footholds (4, 3)
    and the planned joint velocities (12,) into the other outs.

    Array shapes as in :class:`quad.control.types.Observation`; contact (4,) bool,
    since_touchdown (4,) int ticks, liftoff_W (4, 3), v_W and v_cmd_W (3,) COM velocity and command.
    """
    swing_ticks = cycle_ticks - stance_ticks
    stance_s = stance_ticks * tick_s
    swing_s = swing_ticks * tick_s
    # Raibert offset, the same for every leg.
    off = np.empty(2)
    for a in range(2):
        o = v_cmd_W[a] * (stance_s / 2.0) + raibert_gain_s * (v_W[a] - v_cmd_W[a])
        off[a] = min(max(o, -foothold_max_offset_m), foothold_max_offset_m)
    f_cmd = np.empty(3)
    v_plan = np.empty(3)
    for leg in range(4):
        to_td_s = ((cycle_ticks - since_touchdown[leg]) % cycle_ticks) * tick_s
        ground_z = p_foot_W[leg, 2] if contact[leg] else liftoff_W[leg, 2]
        for a in range(2):
            out_foothold_W[leg, a] = p_hip_W[leg, a] + v_cmd_W[a] * to_td_s + off[a]
        out_foothold_W[leg, 2] = ground_z
        if contact[leg]:
            for a in range(3):
                out_p_des_W[leg, a] = p_foot_W[leg, a]
                f_cmd[a] = -forces_W[leg, a] - kd_stance * v_foot_W[leg, a]
                v_plan[a] = 0.0
        else:
            s = min(max(since_touchdown[leg] - stance_ticks, 0) / swing_ticks, 1.0) if swing_s > 0.0 else 0.0
            b, db = _smoothstep(s)
            p_des = np.empty(3)
            for a in range(3):
                delta = out_foothold_W[leg, a] - liftoff_W[leg, a]
                p_des[a] = liftoff_W[leg, a] + delta * b
                v_plan[a] = delta * db / swing_s if swing_s > 0.0 else 0.0
            z0, z1 = liftoff_W[leg, 2], out_foothold_W[leg, 2]
            apex = max(z0, z1) + apex_m
            if s < 0.5:
                z_from, z_to, u = z0, apex, 2.0 * s
            else:
                z_from, z_to, u = apex, z1, 2.0 * s - 1.0
            h, dh = _smoothstep(u)
            p_des[2] = z_from + (z_to - z_from) * h
            v_plan[2] = (z_to - z_from) * 2.0 * dh / swing_s if swing_s > 0.0 else 0.0
            # Cartesian PD with gains diagonal in the trunk frame: F = R K R^T e.
            e_p_B = np.empty(3)
            for i in range(3):
                ep, ev = 0.0, 0.0
                for a in range(3):
                    ep += R_WB[a, i] * (p_des[a] - p_foot_W[leg, a])
                    ev += R_WB[a, i] * (v_plan[a] - v_foot_W[leg, a])
                e_p_B[i] = kp_B[i] * ep + kd_B[i] * ev
            for a in range(3):
                f_cmd[a] = R_WB[a, 0] * e_p_B[0] + R_WB[a, 1] * e_p_B[1] + R_WB[a, 2] * e_p_B[2]
                out_p_des_W[leg, a] = p_des[a]
        # Planned joint velocity: J_leg qd = v_plan - J_base qvel_base_plan (base moves at v_cmd, no rotation).
        rhs = np.empty(3)
        for a in range(3):
            rhs[a] = v_plan[a] - (J_base_W[leg, a, 0] * v_cmd_W[0] + J_base_W[leg, a, 1] * v_cmd_W[1]
                                  + J_base_W[leg, a, 2] * v_cmd_W[2])
        qd_plan = _solve3(J_leg_W[leg], rhs, qd_measured[3 * leg:3 * leg + 3])
        for a in range(3):
            out_v_des_W[leg, a] = v_plan[a]
            out_qd_plan[3 * leg + a] = qd_plan[a]
        for j in range(3):
            t = J_leg_W[leg, 0, j] * f_cmd[0] + J_leg_W[leg, 1, j] * f_cmd[1] + J_leg_W[leg, 2, j] * f_cmd[2]
            t += tau_bias[3 * leg + j] + damping * qd_plan[j]
            lim = torque_limit[3 * leg + j]
            out_tau[3 * leg + j] = min(max(t, -lim), lim)


@njit(cache=True)
def _solve3(a, b, fallback):
    """x with a x = b for a (3, 3) by Cramer's rule; ``fallback`` (3,) when a is singular."""
    c0 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c1 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c2 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c0 + a[0, 1] * c1 + a[0, 2] * c2
    x = np.empty(3)
    if abs(det) < 1e-12:
        for i in range(3):
            x[i] = fallback[i]
        return x
    inv = np.empty((3, 3))
    inv[0, 0], inv[1, 0], inv[2, 0] = c0, c1, c2
    inv[0, 1] = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
    inv[1, 1] = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
    inv[2, 1] = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
    inv[0, 2] = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
    inv[1, 2] = a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
    inv[2, 2] = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    for i in range(3):
        x[i] = (inv[i, 0] * b[0] + inv[i, 1] * b[1] + inv[i, 2] * b[2]) / det
    return x
