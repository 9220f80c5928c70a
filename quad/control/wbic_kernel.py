"""Compiled WBIC: the fast path of :class:`quad.control.wbic.Wbic` (the numpy + OSQP reference).

The task stack is the same sequence of matrix products as in wbic.py. The relaxation QP
(at most 12 variables, 24 one-sided constraints) is solved exactly by a primal active-set
method started at d_r = 0, which is feasible because the MPC's forces lie in the pyramid.
Tests check this kernel against the reference on random and closed-loop inputs.
"""

from __future__ import annotations

import numpy as np
from numba import njit

N_BASE = 6


@njit(cache=True)
def _mm(a, b):
    """a @ b by loops: for these small matrices faster than a BLAS call."""
    n, k = a.shape
    m = b.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for p in range(k):
            aip = a[i, p]
            if aip != 0.0:
                for j in range(m):
                    out[i, j] += aip * b[p, j]
    return out


@njit(cache=True)
def _mv(a, x):
    """a @ x by loops."""
    n, k = a.shape
    out = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for p in range(k):
            acc += a[i, p] * x[p]
        out[i] = acc
    return out


@njit(cache=True)
def _inv3(a):
    """Inverse of a (3, 3) matrix by its adjugate."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
    c02 = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
    det = a[0, 0] * c00 + a[1, 0] * c01 + a[2, 0] * c02
    inv = np.empty((3, 3))
    inv[0, 0], inv[0, 1], inv[0, 2] = c00 / det, c01 / det, c02 / det
    inv[1, 0] = (a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]) / det
    inv[1, 1] = (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) / det
    inv[1, 2] = (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]) / det
    inv[2, 0] = (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]) / det
    inv[2, 1] = (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) / det
    inv[2, 2] = (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]) / det
    return inv


@njit(cache=True)
def _inv_damped(lam, damping):
    for i in range(lam.shape[0]):
        lam[i, i] += damping
    return _inv3(lam) if lam.shape[0] == 3 else np.linalg.inv(lam)


@njit(cache=True)
def _weighted_pinv(J, M_inv, damping):
    """M^-1 J^T (J M^-1 J^T + damping I)^-1."""
    mjt = _mm(M_inv, np.ascontiguousarray(J.T))
    return _mm(mjt, _inv_damped(_mm(J, mjt), damping))


@njit(cache=True)
def _kinematic_pinv(J, damping):
    """J^T (J J^T + damping I)^-1."""
    jt = np.ascontiguousarray(J.T)
    return _mm(jt, _inv_damped(_mm(J, jt), damping))


@njit(cache=True)
def _rotation_from_rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
    R[1, 0], R[1, 1], R[1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
    R[2, 0], R[2, 1], R[2, 2] = -sp, cp * sr, cp * cr
    return R


@njit(cache=True)
def _orientation_error(R_des, R):
    E = R_des @ R.T
    cos = min(max((E[0, 0] + E[1, 1] + E[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    angle = np.arccos(cos)
    axis = np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    if angle < 1e-9:
        return axis / 2.0
    return axis * (angle / (2.0 * np.sin(angle)))


@njit(cache=True)
def active_set_qp(H, g, C, b, max_iter):
    """min 1/2 d' H d + g' d  s.t.  C d <= b, from the feasible start d = 0 (needs b >= 0).

    Primal active-set (Nocedal & Wright, Alg. 16.3). Returns (d, iterations, ok).
    """
    n, m = g.size, b.size
    d = np.zeros(n)
    active = np.zeros(m, dtype=np.bool_)
    for it in range(max_iter):
        idx = np.flatnonzero(active)
        k = idx.size
        kkt = np.zeros((n + k, n + k))
        kkt[:n, :n] = H
        rhs = np.zeros(n + k)
        rhs[:n] = -(H @ d + g)
        for a in range(k):
            kkt[:n, n + a] = C[idx[a]]
            kkt[n + a, :n] = C[idx[a]]
        sol = _solve_kkt(kkt, rhs)
        step = sol[:n]
        if np.max(np.abs(step)) < 1e-10:
            lam = sol[n:]
            if k == 0 or np.min(lam) >= -1e-10:
                return d, it, True
            active[idx[np.argmin(lam)]] = False
            continue
        alpha, blocking = 1.0, -1
        cs = C @ step
        slack = b - C @ d
        for i in range(m):
            if not active[i] and cs[i] > 1e-12:
                t = max(slack[i], 0.0) / cs[i]
                if t < alpha:
                    alpha, blocking = t, i
        d = d + alpha * step
        if blocking >= 0:
            active[blocking] = True
    return d, max_iter, False


@njit(cache=True)
def _solve_kkt(kkt, rhs):
    """Solve the KKT system; least squares if the active rows are dependent (degenerate corner)."""
    try:
        return np.linalg.solve(kkt, rhs)
    except Exception:  # numba raises on a singular matrix
        return np.linalg.lstsq(kkt, rhs)[0]


@njit(cache=True)
def friction_rows(n_forces, mu, f_ref, fz_min, fz_max):
    """One-sided rows C d <= b per force for f = f_ref + d: +-f_x, +-f_y <= mu f_z, fz_min <= f_z <= fz_max."""
    C = np.zeros((6 * n_forces, 3 * n_forces))
    b = np.zeros(6 * n_forces)
    for f in range(n_forces):
        r, c = 6 * f, 3 * f
        fx, fy, fz = f_ref[c], f_ref[c + 1], f_ref[c + 2]
        C[r, c], C[r, c + 2], b[r] = 1.0, -mu, -(fx - mu * fz)
        C[r + 1, c], C[r + 1, c + 2], b[r + 1] = -1.0, -mu, -(-fx - mu * fz)
        C[r + 2, c + 1], C[r + 2, c + 2], b[r + 2] = 1.0, -mu, -(fy - mu * fz)
        C[r + 3, c + 1], C[r + 3, c + 2], b[r + 3] = -1.0, -mu, -(-fy - mu * fz)
        C[r + 4, c + 2], b[r + 4] = 1.0, fz_max - fz
        C[r + 5, c + 2], b[r + 5] = -1.0, fz - fz_min
    return C, b


@njit(cache=True)
def wbic(M, h, J_foot, qd, R_WB, p_com_W, v_com_W, com_W, w_W, contact, forces_W, rpy_des, p_com_des_W,
         v_com_des_W, p_foot_W, v_foot_W, p_foot_des_W, v_foot_des_W, q_leg, qd_plan,
         kp_ori, kd_ori, kp_pos, kd_pos, kp_swing, kd_swing, w_floating, w_reaction, kp_joint, kd_joint,
         pinv_damping, mu, fz_min, fz_max, damping, torque_limit, max_qp_iter,
         out_tau, out_forces_W, out_qdd):
    """Fills out_tau (12,), out_forces_W (4, 3), out_qdd (nv,); returns (qp_ok, qp_iterations)."""
    nv = M.shape[0]
    M_inv = np.linalg.inv(M)
    eye = np.eye(nv)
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
    if n_c > 0:
        N_pre = eye - _mm(_weighted_pinv(J_c, M_inv, pinv_damping), J_c)
        N_kin = eye - _mm(_kinematic_pinv(J_c, pinv_damping), J_c)
    else:
        N_pre = eye.copy()
        N_kin = eye.copy()
    qdd = np.zeros(nv)
    dq = np.zeros(nv)
    qd_cmd = np.zeros(nv)
    n_tasks = 2 + 4 - n_c
    for t in range(n_tasks):
        J = np.zeros((3, nv))
        if t == 0:  # body orientation
            J[:, 3:6] = R_WB
            err = _orientation_error(_rotation_from_rpy(rpy_des[0], rpy_des[1], rpy_des[2]), R_WB)
            xdd = kp_ori * err - kd_ori * w_W
            xd_des = np.zeros(3)
        elif t == 1:  # body (COM) position: v = v_base - [c]x R w_B
            c = com_W
            for i in range(3):
                J[i, i] = 1.0
            sk = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
            J[:, 3:6] = -(sk @ R_WB)
            err = p_com_des_W - p_com_W
            xdd = kp_pos * err + kd_pos * (v_com_des_W - v_com_W)
            xd_des = v_com_des_W.copy()
        else:  # the (t - 2)-th swing foot
            k = -1
            for leg in range(4):
                if not contact[leg]:
                    k += 1
                    if k == t - 2:
                        break
            J[:, :] = J_foot[leg]
            err = p_foot_des_W[leg] - p_foot_W[leg]
            xdd = kp_swing * err + kd_swing * (v_foot_des_W[leg] - v_foot_W[leg])
            xd_des = v_foot_des_W[leg].copy()
        J_pre = _mm(J, N_pre)
        Jbar = _weighted_pinv(J_pre, M_inv, pinv_damping)
        qdd = qdd + _mv(Jbar, xdd - _mv(J, qdd))
        N_pre = N_pre - _mm(_mm(N_pre, Jbar), J_pre)    # = N_pre (I - Jbar J_pre)
        J_kin = _mm(J, N_kin)
        J_kin_pinv = _kinematic_pinv(J_kin, pinv_damping)
        dq = dq + _mv(J_kin_pinv, err - _mv(J, dq))
        qd_cmd = qd_cmd + _mv(J_kin_pinv, xd_des - _mv(J, qd_cmd))
        N_kin = N_kin - _mm(_mm(N_kin, J_kin_pinv), J_kin)  # = N_kin (I - J_kin^+ J_kin)
    residual = _mv(M, qdd) + h
    d_f = np.zeros(N_BASE)
    f_r = f_mpc.copy()
    ok, iters = True, 0
    if n_c > 0:
        M_ff = np.ascontiguousarray(M[:N_BASE, :N_BASE])
        A = np.linalg.solve(M_ff, np.ascontiguousarray(J_c[:, :N_BASE].T))
        b = np.linalg.solve(M_ff, np.ascontiguousarray(residual[:N_BASE]))
        bias = A @ f_mpc - b
        WA = A.copy()
        for i in range(N_BASE):
            WA[i] *= w_floating[i]
        H = A.T @ WA
        for i in range(3 * n_c):
            H[i, i] += w_reaction
        g = WA.T @ bias
        C, rhs = friction_rows(n_c, mu, f_mpc, fz_min, fz_max)
        d_r, iters, ok = active_set_qp(H, g, C, np.maximum(rhs, 0.0), max_qp_iter)
        if not ok:
            d_r = np.zeros(3 * n_c)
        f_r = f_mpc + d_r
        # Remove the active-set solver's rounding from the cone (exact), then the base equation is exact too.
        for f in range(n_c):
            fz = min(max(f_r[3 * f + 2], fz_min), fz_max)
            lim = mu * fz
            f_r[3 * f] = min(max(f_r[3 * f], -lim), lim)
            f_r[3 * f + 1] = min(max(f_r[3 * f + 1], -lim), lim)
            f_r[3 * f + 2] = fz
        d_f = A @ f_r - b
    qdd_final = qdd.copy()
    qdd_final[:N_BASE] += d_f
    tau_full = _mv(M, qdd_final) + h - _mv(np.ascontiguousarray(J_c.T), f_r)
    for j in range(12):
        kp, kd = kp_joint[j % 3], kd_joint[j % 3]
        t = (tau_full[N_BASE + j] + damping * qd_plan[j] + kp * dq[N_BASE + j]
             + kd * (qd_cmd[N_BASE + j] - qd[N_BASE + j]))
        out_tau[j] = min(max(t, -torque_limit[j]), torque_limit[j])
    row = 0
    for leg in range(4):
        for a in range(3):
            out_forces_W[leg, a] = 0.0
        if contact[leg]:
            out_forces_W[leg] = f_r[row:row + 3]
            row += 3
    out_qdd[:] = qdd_final
    return ok, iters
