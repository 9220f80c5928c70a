"""The MPC's compiled kernels (numba): the condensed QP, its scaling, the unconstrained plan, the
warm start and the unscaling of a solution. quad.control.mpc's ConvexMpc calls them; the module
docstring there gives the formulation, and each kernel's docstring what it computes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quad.control.pyramid import project_force, pyramid_rows
from quad.control.qp import NO_BOUND, cholesky_solve

PLAN_ACCEPTED, PLAN_SOLVE, PLAN_NOT_DEFINITE, PLAN_NO_STANCE = 0, 1, 2, 3   # unconstrained_plan's outcomes


@njit(cache=True)
def stance_columns(contacts):
    """Indices (n,) of the stance feet's force components in the (N * 12,) force vector."""
    n_steps = contacts.shape[0]
    columns = np.empty(3 * int(contacts.sum()), dtype=np.int64)
    v = 0
    for k in range(n_steps):
        for leg in range(4):
            if contacts[k, leg]:
                for a in range(3):
                    columns[v] = 12 * k + 3 * leg + a
                    v += 1
    return columns


@njit(cache=True)
def condense_kernel(x0, x_ref, r_W, columns, yaw, q, r_weight, mass, inv_inertia_B, dt):
    """Hessian (n, n) and gradient (n,) of the condensed QP over the stance forces ``columns``.

    For variable c (step j, leg l, axis i), with m = I_W^-1 (r_jl x e_i), alpha_c = [R_z^T m; e_i/mass]
    and beta_c = [m; e_i/mass] (6,): B_d e_c = b_c = [alpha_c dt^2/2; beta_c dt] and A_c B_d e_c =
    a_c = [alpha_c dt; 0]. Block (k, j) of B_qp is b + (k - j) dt a for k >= j (exact, A_c^2 B_d = 0),
    so with Q = diag(q_a, q_b) (6 + 6):
    P_cd = sum over k >= max(j_c, j_d) of (b_c + (k - j_c) dt a_c)' Q (b_d + (k - j_d) dt a_d) + r [c = d]
         = cA(j_c, j_d) <alpha_c, alpha_d>_qa + cB(j_c, j_d) <beta_c, beta_d>_qb + r [c = d],
    cA = S0 dt^4/4 + (S1 + S1') dt^3/2 + S2 dt^2 and cB = S0 dt^2, where S0, S1, S2 are the sums of 1,
    (k - j_d) dt and (k - j_c)(k - j_d) dt^2 over k = max(j_c, j_d) .. N-1. The e_i/mass halves of
    alpha and beta are one-hot, so each product is a 3-vector dot plus one term for equal axes.
    """
    n_steps = x_ref.shape[0]
    n = columns.size
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    inv_i_w = rz @ inv_inertia_B @ rz.T
    alpha = np.empty((n, 3))   # R_z^T m, the rotational half of alpha (its other half is e_i / mass)
    beta = np.empty((n, 3))    # m
    step = np.empty(n, dtype=np.int64)
    axis_of = np.empty(n, dtype=np.int64)
    for v in range(n):
        col = columns[v]
        j, rem = col // 12, col % 12
        leg, axis = rem // 3, rem % 3
        step[v], axis_of[v] = j, axis
        rx, ry, rz_ = r_W[j, leg, 0], r_W[j, leg, 1], r_W[j, leg, 2]
        if axis == 0:    # r x e_x
            c0, c1, c2 = 0.0, rz_, -ry
        elif axis == 1:  # r x e_y
            c0, c1, c2 = -rz_, 0.0, rx
        else:            # r x e_z
            c0, c1, c2 = ry, -rx, 0.0
        for i in range(3):
            beta[v, i] = inv_i_w[i, 0] * c0 + inv_i_w[i, 1] * c1 + inv_i_w[i, 2] * c2
        for i in range(3):
            alpha[v, i] = rz[0, i] * beta[v, 0] + rz[1, i] * beta[v, 1] + rz[2, i] * beta[v, 2]
    # Horizon coefficients per pair of steps (N, N).
    c_a = np.empty((n_steps, n_steps))
    c_b = np.empty((n_steps, n_steps))
    for ju in range(n_steps):
        for jw in range(n_steps):
            first = max(ju, jw)
            cnt = n_steps - first
            tri = cnt * (cnt - 1) / 2.0
            lu, lw = first - ju, first - jw
            s1_sum = (cnt * (lu + lw) + 2.0 * tri) * dt
            s2 = (cnt * lu * lw + (lu + lw) * tri + (cnt - 1) * cnt * (2 * cnt - 1) / 6.0) * dt * dt
            c_a[ju, jw] = cnt * dt ** 4 / 4.0 + s1_sum * dt ** 3 / 2.0 + s2 * dt * dt
            c_b[ju, jw] = cnt * dt * dt
    inv_mass2 = 1.0 / (mass * mass)
    hessian = np.empty((n, n))
    for u in range(n):
        ju, au = step[u], axis_of[u]
        wa0, wa1, wa2 = q[0] * alpha[u, 0], q[1] * alpha[u, 1], q[2] * alpha[u, 2]
        wb0, wb1, wb2 = q[6] * beta[u, 0], q[7] * beta[u, 1], q[8] * beta[u, 2]
        for w in range(u, n):
            dot_a = wa0 * alpha[w, 0] + wa1 * alpha[w, 1] + wa2 * alpha[w, 2]
            dot_b = wb0 * beta[w, 0] + wb1 * beta[w, 1] + wb2 * beta[w, 2]
            if axis_of[w] == au:
                dot_a += q[3 + au] * inv_mass2
                dot_b += q[9 + au] * inv_mass2
            jw = step[w]
            h = c_a[ju, jw] * dot_a + c_b[ju, jw] * dot_b
            hessian[u, w] = h
            hessian[w, u] = h
        hessian[u, u] += r_weight
    # Free response x(k) = x0 + t A x0 + t^2/2 A^2 x0 and its error against the reference.
    ax0 = np.zeros(13)
    ax0[0:3] = rz.T @ x0[6:9]
    ax0[3:6] = x0[9:12]
    ax0[11] = -x0[12]
    a2x0 = np.zeros(13)
    a2x0[5] = -x0[12]
    error = np.empty((n_steps, 12))
    for k in range(n_steps):
        t = dt * (k + 1)
        for i in range(12):
            error[k, i] = x0[i] + t * ax0[i] + t * t / 2.0 * a2x0[i] - x_ref[k, i]
    # Suffix sums over k >= j of e_k and (k - j) dt e_k, for each step j.
    e_m = np.zeros((n_steps + 1, 12))
    e_t = np.zeros((n_steps + 1, 12))
    for j in range(n_steps - 1, -1, -1):
        for i in range(12):
            e_m[j, i] = e_m[j + 1, i] + error[j, i]
            e_t[j, i] = e_t[j + 1, i] + e_m[j + 1, i] * dt
    # gradient_c = sum over k >= j_c of (b_c + (k - j_c) dt a_c)' Q e_k.
    gradient = np.empty(n)
    for v in range(n):
        j, ax = step[v], axis_of[v]
        acc = 0.0
        for i in range(3):
            acc += q[i] * alpha[v, i] * (dt * dt / 2.0 * e_m[j, i] + dt * e_t[j, i])
            acc += q[6 + i] * beta[v, i] * dt * e_m[j, 6 + i]
        acc += q[3 + ax] / mass * (dt * dt / 2.0 * e_m[j, 3 + ax] + dt * e_t[j, 3 + ax])
        acc += q[9 + ax] / mass * dt * e_m[j, 9 + ax]
        gradient[v] = acc
    return hessian, gradient


@njit(cache=True)
def scaled_qp(P, q, fz_min, fz_max):
    """Per-force scaling u = d z of the QP.

    Returns d (n,), D P D (n, n), D q (n,), and the lower and upper bounds (5n/3,) of
    :func:`~quad.control.pyramid.friction_matrix`'s rows in z (-NO_BOUND: none).
    """
    n = q.size
    n_forces = n // 3
    d = np.empty(n)
    for f in range(n_forces):
        mean_diag = (P[3 * f, 3 * f] + P[3 * f + 1, 3 * f + 1] + P[3 * f + 2, 3 * f + 2]) / 3.0
        d[3 * f] = d[3 * f + 1] = d[3 * f + 2] = 1.0 / np.sqrt(mean_diag)
    p_scaled = np.empty((n, n))
    for row in range(n):
        for col in range(n):
            p_scaled[row, col] = P[row, col] * d[row] * d[col]
    q_scaled = q * d
    lower = np.full(5 * n_forces, -NO_BOUND)
    upper = np.zeros(5 * n_forces)
    for f in range(n_forces):
        lower[5 * f + 4] = fz_min / d[3 * f]
        upper[5 * f + 4] = fz_max / d[3 * f]
    return d, p_scaled, q_scaled, lower, upper


@njit(cache=True)
def unconstrained_plan(x0, x_ref, r_W, contacts, yaw, q, r_weight, mass, inv_inertia_B, dt, fz_min, fz_max, mu,
                       primal_tol, out_forces, ws_P, ws_q, ws_d, ws_lower, ws_upper, ws_columns, ws_z):
    """The scaled QP of a solve and its unconstrained step, in one call: what quad.control.mpc.condense,
    :func:`scaled_qp` and DaqpSolver's first step (quad.control.qp.unconstrained_step, then the
    check of every row to ``primal_tol``) compute, the same operations in the same order.

    Returns (plan, n, n_z): n variables, a step of n_z (n, or 0 when there is none). plan
    PLAN_ACCEPTED: the step meets every row, and out_forces (N * 12,) holds it unscaled and projected
    (as :func:`accept` with zero multipliers). Otherwise the workspace ``ws_*`` (sized for N * 12
    variables) holds the QP for the solver, in its first n (rows: 5 n / 3) entries: P (n, n) in
    ws_P[:n, :n], q, d, lower, upper, columns, and the step in ws_z[:n_z]: PLAN_SOLVE, a row is
    violated (or the step is not finite, or lower > upper somewhere: then n_z = 0);
    PLAN_NOT_DEFINITE, P is not positive definite (n_z = 0); PLAN_NO_STANCE, no stance force in the
    horizon (n = 0). Only these three small numbers are returned: an array returned to Python costs
    a boxing each, and most solves (the accepted ones) need none.
    """
    columns = stance_columns(contacts)
    n = columns.size
    if n == 0:
        return PLAN_NO_STANCE, 0, 0
    hessian, gradient = condense_kernel(x0, x_ref, r_W, columns, yaw, q, r_weight, mass, inv_inertia_B, dt)
    d, p_scaled, q_scaled, lower, upper = scaled_qp(hessian, gradient, fz_min, fz_max)
    plan, z = PLAN_SOLVE, np.empty(0)
    if not np.any(lower > upper):
        try:
            z = cholesky_solve(p_scaled, q_scaled)
        except Exception:  # LinAlgError: not positive definite
            plan = PLAN_NOT_DEFINITE
        if plan == PLAN_SOLVE and not pyramid_violated(z, lower, upper, mu, primal_tol):
            out_forces[:] = 0.0
            for v in range(n):
                out_forces[columns[v]] = z[v] * d[v]
            for k in range(contacts.shape[0]):
                for leg in range(4):
                    project_force(out_forces, 12 * k + 3 * leg, contacts[k, leg], mu, fz_min, fz_max)
            return PLAN_ACCEPTED, n, n
    ws_P[:n, :n] = p_scaled
    ws_q[:n], ws_d[:n], ws_columns[:n], ws_z[:z.size] = q_scaled, d, columns, z
    ws_lower[:lower.size], ws_upper[:upper.size] = lower, upper
    return plan, n, z.size


@njit(cache=True)
def pyramid_violated(z, lower, upper, mu, tol):
    """Whether any row of dense_friction_matrix(n / 3, mu) z leaves [lower - tol, upper + tol] (NaN: yes).

    Row by row it is the sum quad.control.qp._violated forms with the dense rows: their zero
    entries add signed zeros only, so the three products of a force, summed in the same order,
    give the same value."""
    P = pyramid_rows(mu)
    for f in range(z.size // 3):
        z0, z1, z2 = z[3 * f], z[3 * f + 1], z[3 * f + 2]
        for i in range(5):
            if i < 4:
                acc = 0.0 + P[i, 0] * z0
                acc += P[i, 1] * z1
                acc += P[i, 2] * z2
            else:
                acc = 0.0 + 0.0 * z0
                acc += 0.0 * z1
                acc += 1.0 * z2
            r = 5 * f + i
            if not (acc <= upper[r] + tol and acc >= lower[r] - tol):
                return True
    return False


@njit(cache=True)
def warm_start(last_forces_W, last_duals, contacts, columns, d):
    """The solver's warm start in the scaled variables: x (n,) the previous plan shifted by one step
    (the last step repeated) at this QP's columns, divided by d; y (5 n / 3,) its duals per stance
    force, in the same order, times d."""
    n_steps = last_forces_W.shape[0]
    flat = np.empty(n_steps * 12)
    for k in range(n_steps):
        src = min(k + 1, n_steps - 1)
        for leg in range(4):
            for a in range(3):
                flat[12 * k + 3 * leg + a] = last_forces_W[src, leg, a]
    x = np.empty(columns.size)
    for v in range(columns.size):
        x[v] = flat[columns[v]] / d[v]
    y = np.empty(5 * (columns.size // 3))
    r = 0
    for k in range(n_steps):
        src = min(k + 1, n_steps - 1)
        for leg in range(4):
            if contacts[k, leg]:
                for j in range(5):
                    y[5 * r + j] = last_duals[src, leg, j] * d[3 * r]
                r += 1
    return x, y


@njit(cache=True)
def accept(x, y, d, columns, contacts, mu, fz_min, fz_max, out_forces):
    """Unscale the solver's solution into out_forces (N * 12,), projected onto the bounds and the pyramid
    exactly (as quad.control.mpc.project_to_cone); returns the duals (N, 4, 5) in force units."""
    n_steps = contacts.shape[0]
    out_forces[:] = 0.0
    for v in range(columns.size):
        out_forces[columns[v]] = x[v] * d[v]
    duals = np.zeros((n_steps, 4, 5))
    r = 0
    for k in range(n_steps):
        for leg in range(4):
            base = 12 * k + 3 * leg
            if contacts[k, leg]:
                for j in range(5):
                    duals[k, leg, j] = y[5 * r + j] / d[3 * r]
                r += 1
            project_force(out_forces, base, contacts[k, leg], mu, fz_min, fz_max)
    return duals


@njit(cache=True)
def shifted(forces_W, contacts):
    """A plan (N, 4, 3) shifted by one step (the last step repeated), swing feet zeroed by contacts (N, 4)."""
    n = forces_W.shape[0]
    out = np.zeros_like(forces_W)
    for k in range(n):
        src = min(k + 1, n - 1)
        for leg in range(4):
            if contacts[k, leg]:
                out[k, leg] = forces_W[src, leg]
    return out
