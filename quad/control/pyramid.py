"""The friction pyramid, once: its rows and the exact projection of a force onto it.

Flat ground, world frame: a stance force f satisfies +-f_x <= mu f_z, +-f_y <= mu f_z and
fz_min <= f_z <= fz_max. The MPC (quad.control.mpc: its OSQP rows and the unscaling of its
solution) and the WBIC (quad.control.wbic_qp and wbic_kernel) both use these two functions.
"""

from __future__ import annotations

import numpy as np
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
