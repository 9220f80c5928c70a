"""Compiled WBIC: the fast path of :class:`quad.control.wbic.Wbic` (the numpy + OSQP reference).

The task stack: on a quadruped every foot is either a contact constraint or a swing task, so
the stack (contact, orientation, position, swing feet) is 18 equations in 18 accelerations.
Where every leg Jacobian is regular it is solved in closed form (:func:`square_stack`, about
1 us); near a singular leg it falls back to the prioritised null-space projections of wbic.py
(:func:`general_stack`, the same sequence of products, about 20 us), where the damping of the
pseudo-inverses makes a difference. The relaxation QP (at most 12 variables, 24 one-sided
constraints) is solved exactly by a primal active-set method started at d_r = 0, which is
feasible because the MPC's forces lie in the pyramid. Tests check both stacks against each
other and the kernel against the reference on random and closed-loop inputs.
"""

from __future__ import annotations

import numpy as np
from numba import njit

N_BASE = 6
# square_stack hands over to general_stack below this |det J_leg| / ||J_leg||_F^3 (a leg within
# about a hundredth of a singular pose, where the damping of the pseudo-inverses matters).
MIN_LEG_CONDITIONING = 1e-3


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
def _cholesky(a):
    """Lower Cholesky factor of a symmetric positive definite (n, n); (L, ok), ok False if a pivot <= 0."""
    n = a.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = a[j, j]
        for p in range(j):
            d -= L[j, p] * L[j, p]
        if not d > 0.0:
            return L, False
        d = np.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            s = a[i, j]
            for p in range(j):
                s -= L[i, p] * L[j, p]
            L[i, j] = s / d
    return L, True


@njit(cache=True)
def _cholesky_solve(L, B):
    """X with L L' X = B for B (n, m)."""
    n, m = B.shape
    X = B.copy()
    for c in range(m):
        for i in range(n):                  # forward: L y = b
            s = X[i, c]
            for p in range(i):
                s -= L[i, p] * X[p, c]
            X[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):      # backward: L' x = y
            s = X[i, c]
            for p in range(i + 1, n):
                s -= L[p, i] * X[p, c]
            X[i, c] = s / L[i, i]
    return X


@njit(cache=True)
def _spd_solve(a, B):
    """a^-1 B for symmetric positive definite a (n, n), B (n, m); LAPACK if a is not numerically PD."""
    L, ok = _cholesky(a)
    if ok:
        return _cholesky_solve(L, B)
    return np.linalg.solve(a, B)


@njit(cache=True)
def _spd_inverse(a):
    """Inverse of a symmetric positive definite (n, n), by Cholesky (small sizes: no LAPACK call)."""
    if a.shape[0] == 3:
        return _inv3(a)
    return _spd_solve(a, np.eye(a.shape[0]))


@njit(cache=True)
def _inv_damped(lam, damping):
    for i in range(lam.shape[0]):
        lam[i, i] += damping
    return _spd_inverse(lam)


@njit(cache=True)
def _mm_nt(a, b):
    """a @ b.T for a (n, k), b (m, k): inner products of rows (contiguous, vectorisable)."""
    n, k = a.shape
    m = b.shape[0]
    out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for p in range(k):
                acc += a[i, p] * b[j, p]
            out[i, j] = acc
    return out


@njit(cache=True)
def _solve_rows(L, L_T, B):
    """X (m, n) whose rows are a^-1 b_r for the rows b_r of B (m, n), given the Cholesky factor
    L (n, n) of a and its transpose L_T (both row-major, so every loop runs along a row)."""
    m, n = B.shape
    X = np.empty((m, n))
    y = np.empty(n)
    for r in range(m):
        for i in range(n):                  # L y = b
            acc = B[r, i]
            for p in range(i):
                acc -= L[i, p] * y[p]
            y[i] = acc / L[i, i]
        for i in range(n - 1, -1, -1):      # L' x = y
            acc = y[i]
            for p in range(i + 1, n):
                acc -= L_T[i, p] * X[r, p]
            X[r, i] = acc / L[i, i]
    return X


@njit(cache=True)
def _pinv_T(J, L, L_T, weighted, damping):
    """Transpose (m, nv) of the damped inverse of J (m, nv): of the dynamically consistent
    M^-1 J^T (J M^-1 J^T + damping I)^-1 if ``weighted`` (L, L_T: the Cholesky factor of M and
    its transpose), else of J^T (J J^T + damping I)^-1. The transpose is inv(lam) G with
    G = J M^-1 (or J)."""
    G = _solve_rows(L, L_T, J) if weighted else J.copy()
    return _mm(_inv_damped(_mm_nt(J, G), damping), G)


@njit(cache=True)
def _project_out(N, J, pinv_T):
    """N <- N (I - J^+ J) in place, for N (nv, nv), J (m, nv) and pinv_T = (J^+)^T (m, nv)."""
    K = _mm_nt(N, pinv_T)                     # (nv, m) = N J^+
    nv, m = K.shape
    for i in range(nv):
        for r in range(m):
            k = K[i, r]
            if k != 0.0:
                for j in range(nv):
                    N[i, j] -= k * J[r, j]


@njit(cache=True)
def _step_towards(x, J, pinv_T, target):
    """x <- x + J^+ (target - J x) in place, for x (nv,), J (m, nv), pinv_T = (J^+)^T (m, nv)."""
    m, nv = J.shape
    for r in range(m):
        e = target[r]
        for j in range(nv):
            e -= J[r, j] * x[j]
        for j in range(nv):
            x[j] += pinv_T[r, j] * e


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
    E = _mm_nt(R_des, R)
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
        rhs[:n] = -(_mv(H, d) + g)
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
        cs = _mv(C, step)
        slack = b - _mv(C, d)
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
    x, ok = _lu_solve(kkt, rhs)
    if ok:
        return x
    return np.linalg.lstsq(kkt, rhs)[0]


@njit(cache=True)
def _lu_solve(a, b):
    """x with a x = b by Gaussian elimination with partial pivoting; (x, ok), ok False if a pivot is
    below 1e-12 of the largest entry (then the caller falls back to least squares)."""
    n = b.size
    A = a.copy()
    x = b.copy()
    tol = 1e-12 * max(np.max(np.abs(A)), 1e-300)
    for k in range(n):
        piv = k
        for i in range(k + 1, n):
            if abs(A[i, k]) > abs(A[piv, k]):
                piv = i
        if abs(A[piv, k]) <= tol:
            return x, False
        if piv != k:
            for j in range(n):
                A[k, j], A[piv, j] = A[piv, j], A[k, j]
            x[k], x[piv] = x[piv], x[k]
        for i in range(k + 1, n):
            f = A[i, k] / A[k, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
                x[i] -= f * x[k]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, n):
            s -= A[i, j] * x[j]
        x[i] = s / A[i, i]
    return x, True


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
def task_targets(R_WB, p_com_W, v_com_W, w_W, contact, rpy_des, p_com_des_W, v_com_des_W, p_foot_W, v_foot_W,
                 p_foot_des_W, v_foot_des_W, kp_ori, kd_ori, kp_pos, kd_pos, kp_swing, kd_swing):
    """Commanded accelerations, position errors and desired velocities of the tasks, each (6, 3):
    rows 0 body orientation, 1 body (COM) position, 2 + leg the feet (zero for stance feet, whose
    rows are the contact constraint J_c qdd = 0)."""
    xdd = np.zeros((6, 3))
    err = np.zeros((6, 3))
    xd = np.zeros((6, 3))
    err[0] = _orientation_error(_rotation_from_rpy(rpy_des[0], rpy_des[1], rpy_des[2]), R_WB)
    for a in range(3):
        xdd[0, a] = kp_ori * err[0, a] - kd_ori * w_W[a]
        err[1, a] = p_com_des_W[a] - p_com_W[a]
        xdd[1, a] = kp_pos * err[1, a] + kd_pos * (v_com_des_W[a] - v_com_W[a])
        xd[1, a] = v_com_des_W[a]
    for leg in range(4):
        if not contact[leg]:
            for a in range(3):
                err[2 + leg, a] = p_foot_des_W[leg, a] - p_foot_W[leg, a]
                xdd[2 + leg, a] = kp_swing * err[2 + leg, a] + kd_swing * (v_foot_des_W[leg, a] - v_foot_W[leg, a])
                xd[2 + leg, a] = v_foot_des_W[leg, a]
    return xdd, err, xd


@njit(cache=True)
def _body_jacobian(task, R_WB, com_W, nv):
    """(3, nv) Jacobian of the orientation (task 0: w_W = R w_B) or COM position task (1:
    v_com = v_base - [c]x R w_B) w.r.t. MuJoCo's qvel (base: world linear, body angular)."""
    J = np.zeros((3, nv))
    if task == 0:
        J[:, 3:6] = R_WB
    else:
        c = com_W
        for i in range(3):
            J[i, i] = 1.0
        sk = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
        J[:, 3:6] = -_mm(sk, R_WB)
    return J


@njit(cache=True)
def general_stack(M, J_foot, R_WB, com_W, contact, xdd, err, xd, pinv_damping):
    """The prioritised task stack with explicit null-space projectors: contact constraint, body
    orientation, body position, swing feet in leg order. Returns qdd, dq, qd_cmd (nv,) each."""
    nv = M.shape[0]
    L_M, pd = _cholesky(M)
    if not pd:
        raise ValueError("wbic: the mass matrix is not positive definite")
    L_M_T = np.ascontiguousarray(L_M.T)
    n_c = 0
    for leg in range(4):
        n_c += contact[leg]
    J_c = np.zeros((3 * n_c, nv))
    row = 0
    for leg in range(4):
        if contact[leg]:
            J_c[row:row + 3] = J_foot[leg]
            row += 3
    N_pre = np.eye(nv)
    N_kin = np.eye(nv)
    if n_c > 0:
        _project_out(N_pre, J_c, _pinv_T(J_c, L_M, L_M_T, True, pinv_damping))
        _project_out(N_kin, J_c, _pinv_T(J_c, L_M, L_M_T, False, pinv_damping))
    qdd = np.zeros(nv)
    dq = np.zeros(nv)
    qd_cmd = np.zeros(nv)
    tasks = [0, 1]
    for leg in range(4):
        if not contact[leg]:
            tasks.append(2 + leg)
    for t in range(len(tasks)):
        row = tasks[t]
        J = _body_jacobian(row, R_WB, com_W, nv) if row < 2 else np.ascontiguousarray(J_foot[row - 2])
        # qdd += Jbar_pre (xdd - J qdd), N_pre <- N_pre (I - Jbar_pre J_pre); the same at the
        # kinematic level for the joint position and velocity commands.
        J_pre = _mm(J, N_pre)
        Jbar_T = _pinv_T(J_pre, L_M, L_M_T, True, pinv_damping)
        _step_towards(qdd, J, Jbar_T, xdd[row])
        J_kin = _mm(J, N_kin)
        J_kin_pinv_T = _pinv_T(J_kin, L_M, L_M_T, False, pinv_damping)
        _step_towards(dq, J, J_kin_pinv_T, err[row])
        _step_towards(qd_cmd, J, J_kin_pinv_T, xd[row])
        if t < len(tasks) - 1:  # the last task's projectors are not used
            _project_out(N_pre, J_pre, Jbar_T)
            _project_out(N_kin, J_kin, J_kin_pinv_T)
    return qdd, dq, qd_cmd


@njit(cache=True)
def square_stack(J_foot, R_WB, com_W, xdd, err, xd, min_leg_conditioning):
    """The task stack solved in closed form. Returns (qdd, dq, qd_cmd (nv,), ok).

    With every foot either in contact (3 constraint rows) or a swing task (3 rows), the contact
    constraint, the two body tasks and the swing tasks are 18 equations in the 18 accelerations:
    the stack is square, so where it is regular every task is met exactly and the priorities
    (and the metric of the pseudo-inverses) do not change the answer. It is block triangular:
    the body tasks give the base, w_B = R^T t_ori and v_base = t_pos + c x t_ori; each foot's row
    J_base b + J_leg b_leg = t_foot gives its leg. ``ok`` is False, and the caller takes
    :func:`general_stack`, where a leg Jacobian is near singular (|det J_leg| / ||J_leg||_F^3 below
    ``min_leg_conditioning``), which is where the damped pseudo-inverses differ. Leg dofs are
    6 + 3 leg .. 6 + 3 leg + 2 (the Go2 MJCF's order, as elsewhere in this kernel).
    """
    nv = J_foot.shape[2]
    out = np.zeros((3, nv))
    targets = (xdd, err, xd)
    for lvl in range(3):
        t = targets[lvl]
        b = out[lvl]
        for i in range(3):   # w_B = R^T t_ori
            b[3 + i] = R_WB[0, i] * t[0, 0] + R_WB[1, i] * t[0, 1] + R_WB[2, i] * t[0, 2]
        c, o = com_W, t[0]    # v_base = t_pos + [c]x R w_B = t_pos + c x t_ori
        b[0] = t[1, 0] + (c[1] * o[2] - c[2] * o[1])
        b[1] = t[1, 1] + (c[2] * o[0] - c[0] * o[2])
        b[2] = t[1, 2] + (c[0] * o[1] - c[1] * o[0])
    for leg in range(4):
        J_leg = np.ascontiguousarray(J_foot[leg, :, N_BASE + 3 * leg:N_BASE + 3 * leg + 3])
        scale = 0.0
        for i in range(3):
            for j in range(3):
                scale += J_leg[i, j] * J_leg[i, j]
        det = (J_leg[0, 0] * (J_leg[1, 1] * J_leg[2, 2] - J_leg[1, 2] * J_leg[2, 1])
               - J_leg[0, 1] * (J_leg[1, 0] * J_leg[2, 2] - J_leg[1, 2] * J_leg[2, 0])
               + J_leg[0, 2] * (J_leg[1, 0] * J_leg[2, 1] - J_leg[1, 1] * J_leg[2, 0]))
        if not abs(det) >= min_leg_conditioning * scale ** 1.5:
            return out[0], out[1], out[2], False
        inv = _inv3(J_leg)
        for lvl in range(3):
            b = out[lvl]
            rhs = np.empty(3)
            for a in range(3):
                acc = targets[lvl][2 + leg, a]
                for j in range(N_BASE):
                    acc -= J_foot[leg, a, j] * b[j]
                rhs[a] = acc
            for i in range(3):
                b[N_BASE + 3 * leg + i] = inv[i, 0] * rhs[0] + inv[i, 1] * rhs[1] + inv[i, 2] * rhs[2]
    return out[0], out[1], out[2], True


@njit(cache=True)
def wbic(M, h, J_foot, qd, R_WB, p_com_W, v_com_W, com_W, w_W, contact, forces_W, rpy_des, p_com_des_W,
         v_com_des_W, p_foot_W, v_foot_W, p_foot_des_W, v_foot_des_W, q_leg, qd_plan,
         kp_ori, kd_ori, kp_pos, kd_pos, kp_swing, kd_swing, w_floating, w_reaction, kp_joint, kd_joint,
         pinv_damping, mu, fz_min, fz_max, damping, torque_limit, max_qp_iter,
         out_tau, out_forces_W, out_qdd):
    """Fills out_tau (12,), out_forces_W (4, 3), out_qdd (nv,); returns (qp_ok, qp_iterations).

    The task stack is :func:`square_stack` where it applies, else :func:`general_stack`."""
    nv = M.shape[0]
    xdd, err, xd = task_targets(R_WB, p_com_W, v_com_W, w_W, contact, rpy_des, p_com_des_W, v_com_des_W,
                                p_foot_W, v_foot_W, p_foot_des_W, v_foot_des_W, kp_ori, kd_ori, kp_pos, kd_pos,
                                kp_swing, kd_swing)
    qdd, dq, qd_cmd, regular = square_stack(J_foot, R_WB, com_W, xdd, err, xd, MIN_LEG_CONDITIONING)
    if not regular:
        qdd, dq, qd_cmd = general_stack(M, J_foot, R_WB, com_W, contact, xdd, err, xd, pinv_damping)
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
    residual = _mv(M, qdd) + h
    d_f = np.zeros(N_BASE)
    f_r = f_mpc.copy()
    ok, iters = True, 0
    if n_c > 0:
        M_ff = np.ascontiguousarray(M[:N_BASE, :N_BASE])
        rhs_ff = np.empty((N_BASE, 3 * n_c + 1))     # [J_cf^T | residual_f]
        rhs_ff[:, :3 * n_c] = J_c[:, :N_BASE].T
        rhs_ff[:, 3 * n_c] = residual[:N_BASE]
        sol_ff = _spd_solve(M_ff, rhs_ff)
        A = np.ascontiguousarray(sol_ff[:, :3 * n_c])
        b = sol_ff[:, 3 * n_c].copy()
        bias = _mv(A, f_mpc) - b
        WA = A.copy()
        for i in range(N_BASE):
            WA[i] *= w_floating[i]
        A_T = np.ascontiguousarray(A.T)
        H = _mm_nt(A_T, np.ascontiguousarray(WA.T))
        for i in range(3 * n_c):
            H[i, i] += w_reaction
        g = _mv(np.ascontiguousarray(WA.T), bias)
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
        d_f = _mv(A, f_r) - b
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
