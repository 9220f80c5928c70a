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
from quad.control.small_linalg import cholesky, cholesky_solve_into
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
    n_f = 3 * n_c
    J_c = np.empty((n_f, nv))                   # the stance feet's rows, in leg order
    f_mpc = np.empty(n_f)
    row = 0
    for leg in range(4):
        if contact[leg]:
            for a in range(3):
                for j in range(nv):
                    J_c[row + a, j] = J_foot[leg, a, j]
                f_mpc[row + a] = forces_W[leg, a]
            row += 3
    d_f = np.zeros(6)
    f_r = f_mpc.copy()
    ok, iters = True, 0
    if n_c > 0:
        # The base rows: M_ff [A | b_ff] = [J_cf^T | (M qdd + h)_f], so the base acceleration that
        # the forces f leave over is d_f = A f - b_ff.
        sol_ff = np.empty((6, n_f + 1))
        for i in range(6):
            acc = 0.0
            for p in range(nv):
                acc += M[base + i, p] * qdd[p]
            sol_ff[i, n_f] = acc + h[base + i]
            for c in range(n_f):
                sol_ff[i, c] = J_c[c, base + i]
        M_ff = M[base:base + 6, base:base + 6]
        L_ff, pd = cholesky(M_ff)
        if pd:
            cholesky_solve_into(L_ff, sol_ff)
        else:
            sol_ff = np.linalg.solve(np.ascontiguousarray(M_ff), sol_ff)
        bias = np.empty(6)                        # A f_mpc - b_ff
        WA = np.empty((6, n_f))                   # W A
        for i in range(6):
            acc = 0.0
            for c in range(n_f):
                acc += sol_ff[i, c] * f_mpc[c]
                WA[i, c] = sol_ff[i, c] * wg.weight_floating_base[i]
            bias[i] = acc - sol_ff[i, n_f]
        H = np.empty((n_f, n_f))                  # A^T W A + w_r I
        g = np.empty(n_f)                         # (W A)^T bias
        for i in range(n_f):
            for j in range(n_f):
                acc = 0.0
                for p in range(6):
                    acc += sol_ff[p, i] * WA[p, j]
                H[i, j] = acc
            H[i, i] += wg.weight_reaction_force
            acc = 0.0
            for p in range(6):
                acc += WA[p, i] * bias[p]
            g[i] = acc
        C, rhs = friction_rows(n_c, mu, f_mpc, fz_min, fz_max)
        for i in range(rhs.size):                 # np.maximum(rhs, 0.0), a NaN kept
            v = rhs[i]
            rhs[i] = v if (v >= 0.0 or v != v) else 0.0
        d_r, iters, ok = active_set_qp(H, g, C, rhs, wg.max_qp_iterations)
        for c in range(n_f):
            f_r[c] = f_mpc[c] + (d_r[c] if ok else 0.0)
        # Remove the active-set solver's rounding from the cone (exact), then the base equation is exact too.
        for f in range(n_c):
            project_force(f_r, 3 * f, True, mu, fz_min, fz_max)
        for i in range(6):
            acc = 0.0
            for c in range(n_f):
                acc += sol_ff[i, c] * f_r[c]
            d_f[i] = acc - sol_ff[i, n_f]
    for i in range(6):                            # the base corrected in place (qdd is this call's own array)
        qdd[base + i] += d_f[i]
    damping, torque_limit = wg.joint_damping_Nms_per_rad, wg.torque_limit_Nm
    for j in range(12):
        kp, kd, dof = wg.kp_joint_Nm_per_rad[j % 3], wg.kd_joint_Nms_per_rad[j % 3], leg_dof[j]
        acc = 0.0                                 # tau_full[dof] = (M qdd + h - J_c^T f_r)[dof]
        for p in range(nv):
            acc += M[dof, p] * qdd[p]
        reaction = 0.0
        for c in range(n_f):
            reaction += J_c[c, dof] * f_r[c]
        tau_full = (acc + h[dof]) - reaction
        t = tau_full + damping * b.qd_plan[j] + kp * dq[dof] + kd * (qd_cmd[dof] - qd[dof])
        b.tau_Nm[j] = min(max(t, -torque_limit[j]), torque_limit[j])
    row = 0
    for leg in range(4):
        for a in range(3):
            b.forces_W[leg, a] = 0.0
        if contact[leg]:
            b.forces_W[leg] = f_r[row:row + 3]
            row += 3
    b.qdd[:] = qdd
    return ok, iters


@njit(cache=True)
def wbic_packed(obs, buf, p_com_des_W, wg):
    """:func:`wbic` on the (1,) record arrays themselves (a record passed alone from Python is a
    copy, so its outputs would be lost)."""
    return wbic(obs[0], buf[0], p_com_des_W, wg[0])
