"""Swing legs: Raibert-style footholds, a smooth swing trajectory and Cartesian PD.

All functions are pure and vectorised over the four legs. The foothold's two formulas are
numba ufuncs (:func:`raibert_offset`, :func:`foothold_coordinate`) that the compiled tick
(quad.control.kernels, tick_kernel) calls on scalars and :func:`footholds` on arrays.
"""

from __future__ import annotations

import numpy as np
from numba import vectorize


@vectorize(["float64(float64, float64, float64, float64, float64)"], cache=True)
def raibert_offset(v, v_cmd, stance_s, gain_s, max_offset_m):
    """Foothold offset from the carried-forward hip along one horizontal axis, m:
    v_cmd T_stance / 2 + k (v - v_cmd), clamped to +-max_offset_m."""
    o = v_cmd * (stance_s / 2.0) + gain_s * (v - v_cmd)
    return min(max(o, -max_offset_m), max_offset_m)


@vectorize(["float64(float64, float64, float64, float64)"], cache=True)
def foothold_coordinate(p_hip, v_cmd, time_ahead_s, offset):
    """One horizontal foothold coordinate, m: the hip carried forward at the command for
    ``time_ahead_s``, plus the Raibert offset."""
    return p_hip + v_cmd * time_ahead_s + offset


def footholds(*, p_hip_W: np.ndarray, v_W: np.ndarray, v_cmd_W: np.ndarray, time_ahead_s: np.ndarray,
              stance_s: float, gain_s: float, max_offset_m: float, ground_z_m: np.ndarray) -> np.ndarray:
    """Touchdown points (..., 4, 3).

    The hip is carried forward at the commanded velocity for ``time_ahead_s`` (..., 4) and the
    foot lands at  v_cmd T_stance / 2 + k (v - v_cmd)  from it, clamped to ``max_offset_m`` per
    axis; z is ``ground_z_m`` (..., 4). p_hip_W (4, 3), v_W and v_cmd_W (3,).
    """
    offset = raibert_offset(v_W[:2], v_cmd_W[:2], stance_s, gain_s, max_offset_m)
    xy = foothold_coordinate(p_hip_W[..., :2], v_cmd_W[:2], np.asarray(time_ahead_s, dtype=float)[..., None], offset)
    return np.concatenate([xy, np.asarray(ground_z_m)[..., None]], axis=-1)


def trajectory(*, p_start_W: np.ndarray, p_end_W: np.ndarray, progress: np.ndarray, swing_s: float,
               apex_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity (4, 3) along the swing at ``progress`` s in [0, 1] (4,).

    xy follows a cubic smoothstep from start to end (zero velocity at both ends); z rises by
    ``apex_m`` over the first half and falls to the end height over the second, each a cubic
    with zero vertical velocity at lift-off, apex and touchdown.
    """
    if swing_s <= 0.0:  # a gait without swing (stand)
        return p_start_W.copy(), np.zeros_like(p_start_W)
    s = np.minimum(progress, 1.0)[:, None]                          # (4, 1), progress >= 0
    delta = p_end_W - p_start_W
    p = p_start_W + delta * (s * s * (3.0 - 2.0 * s))
    v = delta * (6.0 * s * (1.0 - s) / swing_s)
    # Vertical: the first half rises from z0 to the apex, the second falls to z1.
    rising = s < 0.5
    u = 2.0 * s - (~rising)                                          # phase within the half, [0, 1)
    apex = np.maximum(p_start_W[:, 2:3], p_end_W[:, 2:3]) + apex_m
    z_from = np.where(rising, p_start_W[:, 2:3], apex)
    z_to = np.where(rising, apex, p_end_W[:, 2:3])
    p[:, 2:3] = z_from + (z_to - z_from) * (u * u * (3.0 - 2.0 * u))
    v[:, 2:3] = (z_to - z_from) * (12.0 * u * (1.0 - u) / swing_s)
    return p, v


def pd_force(*, p_des_W: np.ndarray, v_des_W: np.ndarray, p_W: np.ndarray, v_W: np.ndarray, R_WB: np.ndarray,
             kp_B: np.ndarray, kd_B: np.ndarray) -> np.ndarray:
    """Cartesian PD force (4, 3) on each foot, gains diagonal in the trunk frame."""
    e_p_B = (p_des_W - p_W) @ R_WB
    e_v_B = (v_des_W - v_W) @ R_WB
    return (kp_B * e_p_B + kd_B * e_v_B) @ R_WB.T
