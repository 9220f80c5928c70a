"""The MPC's condensed QP built the plain way (explicit matrix powers, then B' Q B): the oracle that
quad.control.mpc.condense (the compiled fast path) is tested against. Tests and benches only."""

from __future__ import annotations

import numpy as np

from quad.control import srbd
from quad.control.mpc import CondensedQp


def condense_reference(*, x0: np.ndarray, x_ref: np.ndarray, r_W: np.ndarray, contacts: np.ndarray, yaw: float,
                       q_diag: np.ndarray, r_weight: float, mass_kg: float, inertia_B: np.ndarray,
                       dt: float) -> CondensedQp:
    """The same QP built the plain way: B_qp from explicit matrix powers, then B' Q B."""
    n_steps = x_ref.shape[0]
    a_c = srbd.continuous_a(yaw)
    a_d, b_d = srbd.discretise(a_c, srbd.continuous_b(r_W, yaw, mass_kg, inertia_B), dt)
    n_x, n_u = srbd.N_STATE, srbd.N_INPUT
    a_qp = np.zeros((n_steps * n_x, n_x))
    b_qp = np.zeros((n_steps * n_x, n_steps * n_u))
    for k in range(n_steps):
        a_qp[k * n_x:(k + 1) * n_x] = np.linalg.matrix_power(a_d, k + 1)
        for j in range(k + 1):
            b_qp[k * n_x:(k + 1) * n_x, j * n_u:(j + 1) * n_u] = np.linalg.matrix_power(a_d, k - j) @ b_d[j]
    q_full = np.diag(np.tile(np.append(np.asarray(q_diag, dtype=float), 0.0), n_steps))
    x_ref_full = np.hstack([np.asarray(x_ref, dtype=float), np.zeros((n_steps, 1))]).ravel()
    columns = np.flatnonzero(np.repeat(np.asarray(contacts, dtype=bool).ravel(), 3))
    b_s = b_qp[:, columns]
    hessian = b_s.T @ q_full @ b_s + r_weight * np.eye(columns.size)
    gradient = b_s.T @ q_full @ (a_qp @ x0 - x_ref_full)
    return CondensedQp(P=hessian, q=gradient, columns=columns)
