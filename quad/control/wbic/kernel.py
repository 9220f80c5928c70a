"""Compiled WBIC: the fast path of :class:`quad.reference.wbic.Wbic` (the numpy + OSQP reference).

The task stack (quad.control.wbic.stack): on a quadruped every foot is either a contact
constraint or a swing task, so the stack (contact, orientation, position, swing feet) is 18
equations in 18 accelerations. Where every leg Jacobian is regular it is solved in closed form
(square_stack, about 1 us); near a singular leg it falls back to the prioritised null-space
projections of wbic.py (general_stack, the same sequence of products, about 20 us), where the
damping of the pseudo-inverses makes a difference. The relaxation QP (quad.control.wbic.qp: at
most 12 variables, 24 one-sided constraints) is solved exactly by a primal active-set method
started at d_r = 0, which is feasible because the MPC's forces lie in the pyramid. Tests check
both stacks against each other and the kernel against the reference on random and closed-loop
inputs. Every dof column comes from the model (the gains record's free_dof and leg_dof).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quad.control.pyramid import project_force
from quad.control.small_linalg import mtm, mtv, mv, spd_solve
from quad.control.wbic.qp import active_set_qp, friction_rows
from quad.control.wbic.stack import MIN_LEG_CONDITIONING, general_stack, square_stack, task_targets


@njit(cache=True)
def wbic(o, b, p_com_des_W, wg):
    """One tick of WBIC: fills b.tau_Nm (12,), b.forces_W (4, 3), b.qdd (nv,); returns (qp_ok,
    qp_iterations).

    o: an observation record (quad.control.layout.OBSERVATION: reads M, h, J_foot_W, qvel, R_WB,
    w_W, p_foot_W, v_foot_W); b: the tick's record (TICK: reads the body state ``state`` and its
    ``reference`` (orientation, velocity), com_W, contact, forces_mpc_W, p_foot_des_W,
    v_foot_des_W, qd_plan); p_com_des_W (3,) the COM position target; wg: the WBIC_GAINS record
    (quad.control.gains). The task stack is square_stack where it applies, else general_stack.
    """
    M, h, J_foot, qd, R_WB = o.M, o.h, o.J_foot_W, o.qvel, o.R_WB
    contact, forces_W, x, ref = b.contact, b.forces_mpc_W, b.state, b.reference
    base, leg_dof = wg.free_dof, wg.leg_dof
    mu, fz_min, fz_max = wg.friction_coefficient, wg.force_z_min_N, wg.force_z_max_N
    nv = M.shape[0]
    xdd, err, xd = task_targets(R_WB, x[3:6], x[9:12], o.w_W, contact, ref[0:3], p_com_des_W, ref[9:12],
                                o.p_foot_W, o.v_foot_W, b.p_foot_des_W, b.v_foot_des_W, wg)
    qdd, dq, qd_cmd, regular = square_stack(J_foot, R_WB, b.com_W, xdd, err, xd, base, leg_dof,
                                            MIN_LEG_CONDITIONING)
    if not regular:
        qdd, dq, qd_cmd = general_stack(M, J_foot, R_WB, b.com_W, contact, xdd, err, xd, wg.pinv_damping, base)
    n_c = 0
    for leg in range(4):
        n_c += contact[leg]
    J_c = np.zeros((3 * n_c, nv))
    f_mpc = np.zeros(3 * n_c)
    row = 0
    for leg in range(4):
        if contact[leg]:
            J_c[row:row + 3] = J_foot[leg]
            f_mpc[row:row + 3] = forces_W[leg]
            row += 3
    residual = mv(M, qdd) + h
    d_f = np.zeros(6)
    f_r = f_mpc.copy()
    ok, iters = True, 0
    if n_c > 0:
        M_ff = np.ascontiguousarray(M[base:base + 6, base:base + 6])
        rhs_ff = np.empty((6, 3 * n_c + 1))     # [J_cf^T | residual_f]
        rhs_ff[:, :3 * n_c] = J_c[:, base:base + 6].T
        rhs_ff[:, 3 * n_c] = residual[base:base + 6]
        sol_ff = spd_solve(M_ff, rhs_ff)
        A = np.ascontiguousarray(sol_ff[:, :3 * n_c])
        b_ff = sol_ff[:, 3 * n_c].copy()
        bias = mv(A, f_mpc) - b_ff
        WA = A.copy()
        for i in range(6):
            WA[i] *= wg.weight_floating_base[i]
        H = mtm(A, WA)                            # A^T W A
        for i in range(3 * n_c):
            H[i, i] += wg.weight_reaction_force
        g = mtv(WA, bias)                         # (W A)^T bias
        C, rhs = friction_rows(n_c, mu, f_mpc, fz_min, fz_max)
        d_r, iters, ok = active_set_qp(H, g, C, np.maximum(rhs, 0.0), wg.max_qp_iterations)
        if not ok:
            d_r = np.zeros(3 * n_c)
        f_r = f_mpc + d_r
        # Remove the active-set solver's rounding from the cone (exact), then the base equation is exact too.
        for f in range(n_c):
            project_force(f_r, 3 * f, True, mu, fz_min, fz_max)
        d_f = mv(A, f_r) - b_ff
    qdd_final = qdd.copy()
    qdd_final[base:base + 6] += d_f
    tau_full = mv(M, qdd_final) + h - mtv(J_c, f_r)
    damping, torque_limit = wg.joint_damping_Nms_per_rad, wg.torque_limit_Nm
    for j in range(12):
        kp, kd, dof = wg.kp_joint_Nm_per_rad[j % 3], wg.kd_joint_Nms_per_rad[j % 3], leg_dof[j]
        t = tau_full[dof] + damping * b.qd_plan[j] + kp * dq[dof] + kd * (qd_cmd[dof] - qd[dof])
        b.tau_Nm[j] = min(max(t, -torque_limit[j]), torque_limit[j])
    row = 0
    for leg in range(4):
        for a in range(3):
            b.forces_W[leg, a] = 0.0
        if contact[leg]:
            b.forces_W[leg] = f_r[row:row + 3]
            row += 3
    b.qdd[:] = qdd_final
    return ok, iters


@njit(cache=True)
def wbic_packed(obs, buf, p_com_des_W, wg):
    """:func:`wbic` on the (1,) record arrays themselves (a record passed alone from Python is a
    copy, so its outputs would be lost)."""
    return wbic(obs[0], buf[0], p_com_des_W, wg[0])
