"""The WBIC's relaxation QP, compiled: friction-pyramid rows and an exact primal active-set solver."""

from __future__ import annotations

import numpy as np
from numba import njit

from quad.control.pyramid import pyramid_rows
from quad.control.small_linalg import lu_apply_into, lu_factor


@njit(cache=True)
def active_set_qp(H, g, C, b, max_iter):
    """min 1/2 d' H d + g' d  s.t.  C d <= b, from the feasible start d = 0 (needs b >= 0).

    Primal active-set (Nocedal & Wright, Alg. 16.3). Returns (d, iterations, ok). The KKT matrix
    of an active set is factored once (small_linalg.lu_factor) and serves every iteration until the
    set changes: after a full step the next iteration, which finds the step zero, only substitutes.
    A KKT matrix that elimination cannot factor (dependent active rows) is solved by least squares.
    The right-hand side, the solution and the products with C are written into arrays made once per
    call (each element summed in the order of small_linalg.mv, so the bytes of the plain version).
    """
    n, m = g.size, b.size
    d = np.zeros(n)
    active = np.zeros(m, dtype=np.bool_)
    idx = np.empty(m, dtype=np.int64)
    rhs_all = np.zeros(n + m)                # its rows past n (the active rows' zeros) are never written
    sol_all = np.empty(n + m)
    cs = np.empty(m)
    kkt = np.zeros((n, n))
    U, piv, F, factored = kkt, np.arange(n), kkt, False
    changed = True
    k = 0
    for it in range(max_iter):
        if changed:
            k = 0
            for i in range(m):
                if active[i]:
                    idx[k] = i
                    k += 1
            kkt = np.zeros((n + k, n + k))
            kkt[:n, :n] = H
            for a in range(k):
                kkt[:n, n + a] = C[idx[a]]
                kkt[n + a, :n] = C[idx[a]]
            U, piv, F, factored = lu_factor(kkt)
            changed = False
        rhs, sol = rhs_all[:n + k], sol_all[:n + k]
        for i in range(n):                   # -(H d + g)
            acc = 0.0
            for p in range(n):
                acc += H[i, p] * d[p]
            rhs[i] = -(acc + g[i])
        if factored:
            lu_apply_into(U, piv, F, rhs, sol)
        else:
            sol[:] = np.linalg.lstsq(kkt, rhs)[0]
        largest = 0.0                        # np.max(np.abs(step)), a NaN included
        for i in range(n):
            v = abs(sol[i])
            if v != v:
                largest = v
                break
            largest = max(largest, v)
        if largest < 1e-10:
            if k == 0:
                return d, it, True
            j = 0
            for a in range(1, k):
                if sol[n + a] < sol[n + j]:
                    j = a
            if sol[n + j] >= -1e-10:
                return d, it, True
            active[idx[j]] = False
            changed = True
            continue
        alpha, blocking = 1.0, -1
        for i in range(m):
            acc = 0.0
            for p in range(n):
                acc += C[i, p] * sol[p]
            cs[i] = acc
        for i in range(m):
            if not active[i] and cs[i] > 1e-12:
                acc = 0.0
                for p in range(n):
                    acc += C[i, p] * d[p]
                t = max(b[i] - acc, 0.0) / cs[i]
                if t < alpha:
                    alpha, blocking = t, i
        for i in range(n):
            d[i] = d[i] + alpha * sol[i]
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
