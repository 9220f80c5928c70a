"""The friction pyramid, once: its rows, the constraint matrix of many forces, and the exact
projection of a force onto it.

Flat ground, world frame: a stance force f satisfies +-f_x <= mu f_z, +-f_y <= mu f_z and
fz_min <= f_z <= fz_max. The MPC (quad.control.mpc: its OSQP rows and the unscaling of its
solution) and the WBIC (quad.control.wbic.qp and quad.control.wbic.kernel) both use these functions.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sp
from numba import njit


@njit(cache=True)
def pyramid_rows(mu):
    """The pyramid's rows P (4, 3): P f <= 0 for (f_x, f_y, f_z), in the order +f_x, -f_x, +f_y, -f_y."""
    P = np.zeros((4, 3))
    P[0, 0], P[1, 0], P[2, 1], P[3, 1] = 1.0, -1.0, 1.0, -1.0
    for i in range(4):
        P[i, 2] = -mu
    return P


@njit(cache=True)
def project_force(f, start, on, mu, fz_min, fz_max):
    """Project f[start:start + 3] (f_x, f_y, f_z) in place onto the pyramid and the f_z bounds
    exactly (f_z clipped first, then f_x, f_y to +-mu f_z); a foot not ``on`` the ground gets zero."""
    fz = min(max(f[start + 2], fz_min), fz_max) if on else 0.0
    limit = mu * fz
    f[start] = min(max(f[start], -limit), limit)
    f[start + 1] = min(max(f[start + 1], -limit), limit)
    f[start + 2] = fz


def friction_matrix(n_forces: int, mu: float) -> sp.csc_matrix:
    """Rows (5n, 3n) per force: +-f_x - mu f_z <= 0, +-f_y - mu f_z <= 0, and f_z (bounded)."""
    block = np.vstack([pyramid_rows(mu), [[0.0, 0.0, 1.0]]])   # the pyramid's rows, then f_z
    return sp.kron(sp.eye(n_forces), sp.csc_matrix(block), format="csc")


@functools.lru_cache(maxsize=64)
def dense_friction_matrix(n_forces: int, mu: float) -> np.ndarray:
    """:func:`friction_matrix` as a dense array (5n, 3n), built once per (n, mu) and process (a
    rollout's controller would otherwise spend about 1 ms on each) and shared by every MPC and QP
    solver of the process: nobody may write it. It is left writable only because ``daqp.solve``
    takes its rows as a writable buffer (it reads them; tests/test_qp.py checks the bytes after solves)."""
    return np.ascontiguousarray(friction_matrix(n_forces, mu).toarray(), dtype=float)
