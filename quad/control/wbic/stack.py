"""The WBIC task stack, compiled: task targets, the prioritised null-space stack (general_stack)
and its closed form where every leg Jacobian is regular (square_stack). Dof columns are the
model's (the gains record's free_dof and leg_dof, quad.control.gains.WBIC_GAINS)."""

from __future__ import annotations

import numpy as np
from numba import njit

from quad.control.small_linalg import cholesky, inv3, mm, mm_nt, solve_rows, spd_inverse

# square_stack hands over to general_stack below this |det J_leg| / ||J_leg||_F^3 (a leg within
# about a hundredth of a singular pose, where the damping of the pseudo-inverses matters).
MIN_LEG_CONDITIONING = 1e-3


@njit(cache=True)
def _inv_damped(lam, damping):
    for i in range(lam.shape[0]):
        lam[i, i] += damping
    return spd_inverse(lam)


@njit(cache=True)
def _pinv_T(J, L, L_T, weighted, damping):
    """Transpose (m, nv) of the damped inverse of J (m, nv): of the dynamically consistent
    M^-1 J^T (J M^-1 J^T + damping I)^-1 if ``weighted`` (L, L_T: the Cholesky factor of M and
    its transpose), else of J^T (J J^T + damping I)^-1. The transpose is inv(lam) G with
    G = J M^-1 (or J)."""
    G = solve_rows(L, L_T, J) if weighted else J.copy()
    return mm(_inv_damped(mm_nt(J, G), damping), G)


@njit(cache=True)
def _project_out(N, J, pinv_T):
    """N <- N (I - J^+ J) in place, for N (nv, nv), J (m, nv) and pinv_T = (J^+)^T (m, nv)."""
    K = mm_nt(N, pinv_T)                     # (nv, m) = N J^+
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
    E = mm_nt(R_des, R)
    cos = min(max((E[0, 0] + E[1, 1] + E[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    angle = np.arccos(cos)
    axis = np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    if angle < 1e-9:
        return axis / 2.0
    return axis * (angle / (2.0 * np.sin(angle)))


@njit(cache=True)
def task_targets(R_WB, p_com_W, v_com_W, w_W, contact, rpy_des, p_com_des_W, v_com_des_W, p_foot_W, v_foot_W,
                 p_foot_des_W, v_foot_des_W, wg):
    """Commanded accelerations, position errors and desired velocities of the tasks, each (6, 3):
    rows 0 body orientation, 1 body (COM) position, 2 + leg the feet (zero for stance feet, whose
    rows are the contact constraint J_c qdd = 0). wg: the WBIC_GAINS record (its task gains)."""
    kp_ori, kd_ori, kp_pos, kd_pos = wg.kp_orientation, wg.kd_orientation, wg.kp_position, wg.kd_position
    kp_swing, kd_swing = wg.kp_swing, wg.kd_swing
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
def _body_jacobian(task, R_WB, com_W, nv, free_dof):
    """(3, nv) Jacobian of the orientation (task 0: w_W = R w_B) or COM position task (1:
    v_com = v_base - [c]x R w_B) w.r.t. MuJoCo's qvel (the free joint's dofs from ``free_dof``:
    world linear, body angular)."""
    J = np.zeros((3, nv))
    ang = free_dof + 3
    if task == 0:
        J[:, ang:ang + 3] = R_WB
    else:
        c = com_W
        for i in range(3):
            J[i, free_dof + i] = 1.0
        sk = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
        J[:, ang:ang + 3] = -mm(sk, R_WB)
    return J


@njit(cache=True)
def general_stack(M, J_foot, R_WB, com_W, contact, xdd, err, xd, pinv_damping, free_dof):
    """The prioritised task stack with explicit null-space projectors: contact constraint, body
    orientation, body position, swing feet in leg order. Returns qdd, dq, qd_cmd (nv,) each."""
    nv = M.shape[0]
    L_M, pd = cholesky(M)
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
        J = _body_jacobian(row, R_WB, com_W, nv, free_dof) if row < 2 else np.ascontiguousarray(J_foot[row - 2])
        # qdd += Jbar_pre (xdd - J qdd), N_pre <- N_pre (I - Jbar_pre J_pre); the same at the
        # kinematic level for the joint position and velocity commands.
        J_pre = mm(J, N_pre)
        Jbar_T = _pinv_T(J_pre, L_M, L_M_T, True, pinv_damping)
        _step_towards(qdd, J, Jbar_T, xdd[row])
        J_kin = mm(J, N_kin)
        J_kin_pinv_T = _pinv_T(J_kin, L_M, L_M_T, False, pinv_damping)
        _step_towards(dq, J, J_kin_pinv_T, err[row])
        _step_towards(qd_cmd, J, J_kin_pinv_T, xd[row])
        if t < len(tasks) - 1:  # the last task's projectors are not used
            _project_out(N_pre, J_pre, Jbar_T)
            _project_out(N_kin, J_kin, J_kin_pinv_T)
    return qdd, dq, qd_cmd


@njit(cache=True)
def _base_solution(R_WB, com_W, t, free_dof, b):
    """The free joint's part of b (nv,) from the body tasks' rows of t (6, 3): w_B = R^T t_ori and
    v_base = t_pos + [c]x R w_B = t_pos + c x t_ori."""
    for i in range(3):
        b[free_dof + 3 + i] = R_WB[0, i] * t[0, 0] + R_WB[1, i] * t[0, 1] + R_WB[2, i] * t[0, 2]
    c, o = com_W, t[0]
    b[free_dof] = t[1, 0] + (c[1] * o[2] - c[2] * o[1])
    b[free_dof + 1] = t[1, 1] + (c[2] * o[0] - c[0] * o[2])
    b[free_dof + 2] = t[1, 2] + (c[0] * o[1] - c[1] * o[0])


@njit(cache=True)
def _leg_solution(J_foot, leg, leg_dof, free_dof, inv, t, b):
    """Leg ``leg``'s joints of b (nv,) from its foot row J_base b + J_leg b_leg = t[2 + leg], the
    base part of b already set; inv (3, 3) = J_leg^-1."""
    r0, r1, r2 = t[2 + leg, 0], t[2 + leg, 1], t[2 + leg, 2]
    for j in range(free_dof, free_dof + 6):
        r0 -= J_foot[leg, 0, j] * b[j]
    for j in range(free_dof, free_dof + 6):
        r1 -= J_foot[leg, 1, j] * b[j]
    for j in range(free_dof, free_dof + 6):
        r2 -= J_foot[leg, 2, j] * b[j]
    for i in range(3):
        b[leg_dof[3 * leg + i]] = inv[i, 0] * r0 + inv[i, 1] * r1 + inv[i, 2] * r2


@njit(cache=True)
def square_stack(J_foot, R_WB, com_W, xdd, err, xd, free_dof, leg_dof, min_leg_conditioning):
    """The task stack solved in closed form. Returns (qdd, dq, qd_cmd (nv,), ok).

    With every foot either in contact (3 constraint rows) or a swing task (3 rows), the contact
    constraint, the two body tasks and the swing tasks are 18 equations in the 18 accelerations:
    the stack is square, so where it is regular every task is met exactly and the priorities
    (and the metric of the pseudo-inverses) do not change the answer. It is block triangular:
    the body tasks give the base, w_B = R^T t_ori and v_base = t_pos + c x t_ori; each foot's row
    J_base b + J_leg b_leg = t_foot gives its leg. ``ok`` is False, and the caller takes
    :func:`general_stack`, where a leg Jacobian is near singular (|det J_leg| / ||J_leg||_F^3 below
    ``min_leg_conditioning``), which is where the damped pseudo-inverses differ. Dof columns:
    the free joint's from ``free_dof`` (3 linear, 3 angular), leg ``leg``'s joints
    ``leg_dof[3 leg:3 leg + 3]`` (both from the model, quad.robot.model.Robot).
    """
    nv = J_foot.shape[2]
    qdd, dq, qd_cmd = np.zeros(nv), np.zeros(nv), np.zeros(nv)
    _base_solution(R_WB, com_W, xdd, free_dof, qdd)
    _base_solution(R_WB, com_W, err, free_dof, dq)
    _base_solution(R_WB, com_W, xd, free_dof, qd_cmd)
    J_leg = np.empty((3, 3))
    for leg in range(4):
        for i in range(3):
            for j in range(3):
                J_leg[i, j] = J_foot[leg, i, leg_dof[3 * leg + j]]
        scale = 0.0
        for i in range(3):
            for j in range(3):
                scale += J_leg[i, j] * J_leg[i, j]
        det = (J_leg[0, 0] * (J_leg[1, 1] * J_leg[2, 2] - J_leg[1, 2] * J_leg[2, 1])
               - J_leg[0, 1] * (J_leg[1, 0] * J_leg[2, 2] - J_leg[1, 2] * J_leg[2, 0])
               + J_leg[0, 2] * (J_leg[1, 0] * J_leg[2, 1] - J_leg[1, 1] * J_leg[2, 0]))
        if not abs(det) >= min_leg_conditioning * scale ** 1.5:
            return qdd, dq, qd_cmd, False
        inv = inv3(J_leg)
        _leg_solution(J_foot, leg, leg_dof, free_dof, inv, xdd, qdd)
        _leg_solution(J_foot, leg, leg_dof, free_dof, inv, err, dq)
        _leg_solution(J_foot, leg, leg_dof, free_dof, inv, xd, qd_cmd)
    return qdd, dq, qd_cmd, True
