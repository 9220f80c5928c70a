"""Compiled per-tick leg control: the fast path of swing.py + quad/reference/stance.py.

One call per control tick does, for the four legs, what these pure functions do
one numpy operation at a time: :func:`quad.control.swing.footholds`,
:func:`~quad.control.swing.trajectory`, :func:`~quad.control.swing.pd_force`,
:func:`~quad.reference.stance.jtf_foot_forces`, :func:`~quad.reference.stance.joint_torques`
and :func:`~quad.reference.stance.planned_joint_velocity`, plus the damping and
bias feed-forward and the torque clamp. Those functions stay the reference:
tests check this kernel against them. (A numpy version of the tick costs about
100 us in small-array overhead; this one a few us.)

numba compiles it on first use and caches the machine code beside this file.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quad.control.small_linalg import solve3
from quad.control.swing import foothold_coordinate, raibert_offset


@njit(cache=True)
def _smoothstep(s: float) -> tuple[float, float]:
    """(b, db/ds) of b = 3 s^2 - 2 s^3."""
    return s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s)


@njit(cache=True)
def leg_control(o, b, liftoff_W, lg, v_cmd_W):
    """One tick's leg control: joint torques (12,) into b.tau_Nm; foot targets (position, velocity)
    and footholds (4, 3) into b.p_foot_des_W, b.v_foot_des_W, b.foothold_W, the planned joint
    velocities (12,) into b.qd_plan.

    o: an observation record (quad.control.layout.OBSERVATION), b: the tick's (TICK: reads
    state, contact, since_touchdown, forces_mpc_W), liftoff_W (4, 3), lg: the LEG_GAINS record
    (quad.control.gains), v_cmd_W (3,) commanded COM velocity.
    """
    contact, since_touchdown, forces_W, v_W = b.contact, b.since_touchdown, b.forces_mpc_W, b.state[9:12]
    p_foot_W, v_foot_W, R_WB, J_leg_W, J_base_W = o.p_foot_W, o.v_foot_W, o.R_WB, o.J_leg_W, o.J_base_W
    cycle_ticks, stance_ticks, tick_s = lg.cycle_ticks, lg.stance_ticks, lg.control_tick_s
    kd_stance, damping = lg.kd_N_s_per_m, lg.joint_damping_Nms_per_rad
    kp_B, kd_B, torque_limit = lg.kp_B_N_per_m, lg.kd_B_Ns_per_m, lg.torque_limit_Nm
    swing_ticks = cycle_ticks - stance_ticks
    stance_s = stance_ticks * tick_s
    swing_s = swing_ticks * tick_s
    # Raibert offset, the same for every leg.
    off = np.empty(2)
    for a in range(2):
        off[a] = raibert_offset(v_W[a], v_cmd_W[a], stance_s, lg.raibert_gain_s, lg.foothold_max_offset_m)
    out_tau, out_p_des_W, out_v_des_W, out_foothold_W = b.tau_Nm, b.p_foot_des_W, b.v_foot_des_W, b.foothold_W
    out_qd_plan = b.qd_plan
    f_cmd = np.empty(3)
    v_plan = np.empty(3)
    for leg in range(4):
        to_td_s = ((cycle_ticks - since_touchdown[leg]) % cycle_ticks) * tick_s
        ground_z = p_foot_W[leg, 2] if contact[leg] else liftoff_W[leg, 2]
        for a in range(2):
            out_foothold_W[leg, a] = foothold_coordinate(o.p_hip_W[leg, a], v_cmd_W[a], to_td_s, off[a])
        out_foothold_W[leg, 2] = ground_z
        if contact[leg]:
            for a in range(3):
                out_p_des_W[leg, a] = p_foot_W[leg, a]
                f_cmd[a] = -forces_W[leg, a] - kd_stance * v_foot_W[leg, a]
                v_plan[a] = 0.0
        else:
            s = min(max(since_touchdown[leg] - stance_ticks, 0) / swing_ticks, 1.0) if swing_s > 0.0 else 0.0
            sb, db = _smoothstep(s)
            p_des = np.empty(3)
            for a in range(3):
                delta = out_foothold_W[leg, a] - liftoff_W[leg, a]
                p_des[a] = liftoff_W[leg, a] + delta * sb
                v_plan[a] = delta * db / swing_s if swing_s > 0.0 else 0.0
            z0, z1 = liftoff_W[leg, 2], out_foothold_W[leg, 2]
            apex = max(z0, z1) + lg.apex_height_m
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
        qd_plan = solve3(J_leg_W[leg], rhs, o.qd[3 * leg:3 * leg + 3])
        for a in range(3):
            out_v_des_W[leg, a] = v_plan[a]
            out_qd_plan[3 * leg + a] = qd_plan[a]
        for j in range(3):
            t = J_leg_W[leg, 0, j] * f_cmd[0] + J_leg_W[leg, 1, j] * f_cmd[1] + J_leg_W[leg, 2, j] * f_cmd[2]
            t += o.tau_bias[3 * leg + j] + damping * qd_plan[j]
            lim = torque_limit[3 * leg + j]
            out_tau[3 * leg + j] = min(max(t, -lim), lim)
