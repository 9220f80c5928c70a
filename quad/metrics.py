"""Tracking-error norms of §IV-B and the composite norm of Tables III/V.

Per element i of the 12-element body state (eq. 6 order), the error norm is the
L2 norm over the samples taken at the MPC step:  e_i = ||x_des,i - x_i||_2 =
sqrt(sum_k (x_des,i(k) - x_i(k))^2). The composite is the Euclidean norm of the
10 norms that Tables III and V list, in their order: height, linear velocity
(x, y, z), orientation (roll, pitch, yaw), angular velocity (x, y, z).
Horizontal position is left out of the composite: under a velocity command it
drifts by design.
"""

from __future__ import annotations

import numpy as np

from quad.config import STATE_NAMES

COMPOSITE_ELEMENTS: tuple[str, ...] = ("pz", "vx", "vy", "vz", "roll", "pitch", "yaw", "wx", "wy", "wz")
"""The 10 elements of the composite norm, in the order of Tables III and V."""


def error_norms(state: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per-element L2 error norms (12,) from samples state, reference (K, 12)."""
    state = np.asarray(state, dtype=float)
    reference = np.asarray(reference, dtype=float)
    if state.shape != reference.shape or state.ndim != 2 or state.shape[1] != len(STATE_NAMES):
        raise ValueError(f"state and reference must both be (K, 12); got {state.shape} and {reference.shape}")
    return np.linalg.norm(reference - state, axis=0)


def composite_norm(norms: np.ndarray) -> float:
    """Euclidean norm of the 10 composite elements of a (12,) vector of error norms."""
    norms = np.asarray(norms, dtype=float)
    if norms.shape != (len(STATE_NAMES),):
        raise ValueError(f"expected 12 error norms in eq. 6 order, got shape {norms.shape}")
    idx = [STATE_NAMES.index(name) for name in COMPOSITE_ELEMENTS]
    return float(np.linalg.norm(norms[idx]))


def held_norms(state: np.ndarray, reference: np.ndarray, planned_steps: int) -> np.ndarray:
    """Error norms (12,) over planned_steps samples; state, reference (K, 12) with K <= planned_steps,
    the last sample held for the missing ones (a rollout that fell)."""
    k = state.shape[0]
    if k == 0:
        raise ValueError("no samples")
    if k > planned_steps:
        raise ValueError(f"{k} samples for a window of {planned_steps} MPC steps")
    norms_sq = error_norms(state, reference) ** 2
    last = reference[-1] - state[-1]
    return np.sqrt(norms_sq + (planned_steps - k) * last**2)
