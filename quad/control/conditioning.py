"""Conditioning of the MPC's QP, checked before any simulation.

The condensed QP's Hessian (quad.control.mpc) is ``H = B' Q B + r I``, with B (13 N, 12 N) the
map from the N steps' stance forces to the predicted states. With four feet on the ground, 12
forces drive a 6-D wrench, so ``B' Q B`` is singular whatever Q is: H's smallest eigenvalue is
``r`` (mpc.r_weight), and ``r = 0`` leaves the QP singular (DAQP's Cholesky and the MPC's
per-force scaling divide by it). Its largest eigenvalue grows with Q. So

    cond(H) = 1 + lambda_max(B' Q B) / r,

and for every Q below an upper corner ``Q_hi`` (elementwise), ``lambda_max(B' Q B) <=
lambda_max(B' Q_hi B)``: the bound of a box of Q (a sampled or searched range, a schedule's
nodes) is the bound at its upper corner. The check takes B at a nominal stance: yaw 0, every
foot in stance for the whole horizon, the feet under the hips (:data:`NOMINAL_FOOT_XY_B_M`, the
packaged Go2's) at ``mpc.desired_height_m`` below the COM. Footholds during a gait move the
arms by centimetres, which moves lambda_max by a few percent; :data:`MAX_CONDITION` leaves
room for that and for the Cholesky step's rounding (about 1e-16 * cond relative error).
"""

from __future__ import annotations

import numpy as np

from quad.control import srbd

MAX_CONDITION = 1e12
"""The largest accepted bound on cond(H): float64 Cholesky keeps about 4 significant digits there."""
NOMINAL_FOOT_XY_B_M = np.array([[0.1934, -0.142], [0.1934, 0.142], [-0.1934, -0.142], [-0.1934, 0.142]])
"""Foot positions (4, 2) in the trunk frame at the nominal stance: the packaged Go2's hips."""


def nominal_b(*, horizon_steps: int, step_s: float, height_m: float, mass_kg: float,
              inertia_B: np.ndarray) -> np.ndarray:
    """B (13 N, 12 N): the stance forces of N steps -> the predicted states x(1)..x(N), nominal stance."""
    r_W = np.zeros((4, 3))
    r_W[:, :2] = NOMINAL_FOOT_XY_B_M
    r_W[:, 2] = -height_m
    a_d, b_d = srbd.discretise(srbd.continuous_a(0.0), srbd.continuous_b(r_W, 0.0, mass_kg, inertia_B), step_s)
    n_x, n_u = srbd.N_STATE, srbd.N_INPUT
    b_qp = np.zeros((horizon_steps * n_x, horizon_steps * n_u))
    block = b_d
    for lag in range(horizon_steps):          # block row k, column j holds A_d^(k - j) B_d
        for j in range(horizon_steps - lag):
            k = j + lag
            b_qp[k * n_x:(k + 1) * n_x, j * n_u:(j + 1) * n_u] = block
        block = a_d @ block
    return b_qp


def condition_bound(b_qp: np.ndarray, q_hi: np.ndarray, r_weight: float) -> float:
    """Upper bound on cond(H) for every Q <= q_hi (12,) elementwise, at the stance of ``b_qp``; inf for r = 0."""
    horizon = b_qp.shape[0] // srbd.N_STATE
    q_full = np.tile(np.append(np.asarray(q_hi, dtype=float), 0.0), horizon)     # g (the 13th state) not weighted
    lambda_max = float(np.linalg.eigvalsh((b_qp.T * q_full) @ b_qp)[-1]) if np.all(np.isfinite(q_full)) else np.inf
    if r_weight <= 0.0:
        return float("inf")
    return 1.0 + max(lambda_max, 0.0) / r_weight


def check_condition(b_qp: np.ndarray, q_hi: np.ndarray, r_weight: float, *, q_field: str) -> str | None:
    """None if every Q <= q_hi gives a QP within :data:`MAX_CONDITION`, else the one-line problem
    (naming ``q_field`` and mpc.r_weight)."""
    bound = condition_bound(b_qp, q_hi, r_weight)
    if bound <= MAX_CONDITION:
        return None
    if r_weight <= 0.0:
        return (f"mpc.r_weight: {r_weight!r} makes the MPC's QP singular with any Q ({q_field}): four stance feet "
                "give 12 forces for a 6-D wrench, so H = B'QB + rI needs r > 0")
    return (f"mpc.r_weight and {q_field}: r = {r_weight!r} with Q up to {float(np.max(q_hi)):.6g} makes the MPC's QP "
            f"ill-conditioned (cond(H) up to {bound:.3g} > {MAX_CONDITION:.0e}); raise mpc.r_weight or lower Q")
