"""Small dense linear algebra for the compiled controller (loops: for these sizes faster than
BLAS or LAPACK calls): products, Cholesky and LU solves, and the one 3 x 3 inverse that the leg
control and the WBIC share."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def mm(a, b):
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
def mv(a, x):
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
def mm_nt(a, b):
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
def cholesky(a):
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
def cholesky_solve(L, B):
    """X with L L' X = B for B (n, m)."""
    X = B.copy()
    cholesky_solve_into(L, X)
    return X


@njit(cache=True)
def cholesky_solve_into(L, X):
    """:func:`cholesky_solve` in place: X (n, m) holds B on entry and the solution on return."""
    n, m = X.shape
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


@njit(cache=True)
def spd_solve(a, B):
    """a^-1 B for symmetric positive definite a (n, n), B (n, m); LAPACK if a is not numerically PD."""
    L, ok = cholesky(a)
    if ok:
        return cholesky_solve(L, B)
    return np.linalg.solve(a, B)


@njit(cache=True)
def spd_inverse(a):
    """Inverse of a symmetric positive definite (n, n), by Cholesky (small sizes: no LAPACK call)."""
    if a.shape[0] == 3:
        return inv3(a)
    return spd_solve(a, np.eye(a.shape[0]))


@njit(cache=True)
def solve_rows(L, L_T, B):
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
def lu_factor(a):
    """Gaussian elimination with partial pivoting of a (n, n), recorded so that :func:`lu_apply`
    replays on any right-hand side the operations that eliminating [a | b] applies to b, in the same
    order (so the same bytes as solving each b afresh; a matrix factored once serves several
    right-hand sides). Returns (U (n, n): its upper triangle, piv (n,): the row swapped with row k
    at step k, F (n, n): F[k, i] the multiplier of row i at step k, ok: False if a pivot is at most
    1e-12 of the largest entry, where the caller falls back to least squares)."""
    n = a.shape[0]
    A = a.copy()
    piv = np.arange(n)
    F = np.zeros((n, n))
    tol = 1e-12 * max(np.max(np.abs(A)), 1e-300)
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(A[i, k]) > abs(A[p, k]):
                p = i
        if abs(A[p, k]) <= tol:
            return A, piv, F, False
        piv[k] = p
        if p != k:
            for j in range(n):
                A[k, j], A[p, j] = A[p, j], A[k, j]
        for i in range(k + 1, n):
            f = A[i, k] / A[k, k]
            F[k, i] = f
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
    return A, piv, F, True


@njit(cache=True)
def lu_apply(U, piv, F, b):
    """x with a x = b from a's :func:`lu_factor` (ok): the elimination's operations on b, then back
    substitution."""
    x = np.empty(b.size)
    lu_apply_into(U, piv, F, b, x)
    return x


@njit(cache=True)
def lu_apply_into(U, piv, F, b, x):
    """:func:`lu_apply` written into x (n,) (b is left as it is)."""
    n = b.size
    for i in range(n):
        x[i] = b[i]
    for k in range(n):
        p = piv[k]
        if p != k:
            x[k], x[p] = x[p], x[k]
        for i in range(k + 1, n):
            f = F[k, i]
            if f != 0.0:
                x[i] -= f * x[k]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, n):
            s -= U[i, j] * x[j]
        x[i] = s / U[i, i]


@njit(cache=True)
def adjugate3(a):
    """(adj, det) of a (3, 3) matrix: a^-1 = adj / det, det by the cofactors of the first row."""
    adj = np.empty((3, 3))
    adj[0, 0] = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    adj[1, 0] = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    adj[2, 0] = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    adj[0, 1] = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
    adj[1, 1] = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
    adj[2, 1] = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
    adj[0, 2] = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
    adj[1, 2] = a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
    adj[2, 2] = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    det = a[0, 0] * adj[0, 0] + a[0, 1] * adj[1, 0] + a[0, 2] * adj[2, 0]
    return adj, det


@njit(cache=True)
def inv3(a):
    """Inverse of a (3, 3) matrix by its adjugate (:func:`adjugate3`)."""
    adj, det = adjugate3(a)
    inv = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            inv[i, j] = adj[i, j] / det
    return inv


@njit(cache=True)
def solve3(a, b, fallback):
    """x with a x = b for a (3, 3) by Cramer's rule (:func:`adjugate3`); ``fallback`` (3,) when
    |det a| < 1e-12."""
    adj, det = adjugate3(a)
    x = np.empty(3)
    if abs(det) < 1e-12:
        for i in range(3):
            x[i] = fallback[i]
        return x
    for i in range(3):
        x[i] = (adj[i, 0] * b[0] + adj[i, 1] * b[1] + adj[i, 2] * b[2]) / det
    return x
