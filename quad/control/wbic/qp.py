"""The WBIC's relaxation QP, compiled: friction-pyramid rows and an exact primal active-set solver."""

from __future__ import annotations

import numpy as np
from numba import njit

from quad.control.pyramid import pyramid_rows
from quad.control.small_linalg import lu_apply, lu_factor, mv


@njit(cache=True)
def active_set_qp(H, g, C, b, max_iter):
    """min 1/2 d' H d + g' d  s.t.  C d <= b, from the feasible start d = 0 (needs b >= 0).

    Primal active-set (Nocedal & Wright, Alg. 16.3). Returns (d, iterations, ok). The KKT matrix
    of an active set is factored once (small_linalg.lu_factor) and serves every iteration until the
    set changes: after a full step the next iteration, which finds the step zero, only substitutes.
    A KKT matrix that elimination cannot factor (dependent active rows) is solved by least squares.
    """
    n, m = g.size, b.size
    d = np.zeros(n)
    active = np.zeros(m, dtype=np.bool_)
    kkt = np.zeros((n, n))
    U, piv, F, factored = kkt, np.arange(n), kkt, False
    changed = True
    for it in range(max_iter):
        idx = np.flatnonzero(active)
        k = idx.size
        if changed:
            kkt = np.zeros((n + k, n + k))
            kkt[:n, :n] = H
            for a in range(k):
                kkt[:n, n + a] = C[idx[a]]
                kkt[n + a, :n] = C[idx[a]]
            U, piv, F, factored = lu_factor(kkt)
            changed = False
        rhs = np.zeros(n + k)
        rhs[:n] = -(mv(H, d) + g)
        sol = lu_apply(U, piv, F, rhs) if factored else np.linalg.lstsq(kkt, rhs)[0]
        step = sol[:n]
        if np.max(np.abs(step)) < 1e-10:
            lam = sol[n:]
            if k == 0 or np.min(lam) >= -1e-10:
                return d, it, True
            active[idx[np.argmin(lam)]] = False
            changed = True
            continue
        alpha, blocking = 1.0, -1
        cs = mv(C, step)
        slack = b - mv(C, d)
        for i in range(m):
            if not active[i] and cs[i] > 1e-12:
                t = max(slack[i], 0.0) / cs[i]
                if t < alpha:
                    alpha, blocking = t, i
        d = d + alpha * step
        if blocking >= 0:
            active[blocking] = True
            changed = True
    return d, max_iter, False


@njit(cache=True)
def friction_rows(n_forces, mu, f_ref, fz_min, fz_max):
    """One-sided rows C d <= b per force for f = f_ref + d: the pyramid (quad.control.pyramid), then
    f_z <= fz_max and fz_min <= f_z."""
    P = pyramid_rows(mu)
    C = np.zeros((6 * n_forces, 3 * n_forces))
    b = np.zeros(6 * n_forces)
    for f in range(n_forces):
        r, c = 6 * f, 3 * f
        fx, fy, fz = f_ref[c], f_ref[c + 1], f_ref[c + 2]
        for i in range(4):
            for a in range(3):
                C[r + i, c + a] = P[i, a]
            b[r + i] = -(P[i, 0] * fx + P[i, 1] * fy + P[i, 2] * fz)
        C[r + 4, c + 2], b[r + 4] = 1.0, fz_max - fz
        C[r + 5, c + 2], b[r + 5] = -1.0, fz - fz_min
    return C, b
