"""Single-rigid-body dynamics of eq. 6-8 and their exact zero-order-hold discretisation.

State x (13,) = [roll, pitch, yaw, p (3), w_W (3), v (3), g]: orientation as
Euler angles, COM position, world-frame angular velocity, COM linear velocity
and gravity as a constant 13th state (x13 = g > 0). Input u (12,) stacks the
four ground-reaction forces on the robot in the world frame, legs in
LEG_NAMES order.

Continuous model (eq. 6-7), linearised about the reference yaw psi:

    d/dt Theta = R_z(psi)^T w          (small roll and pitch)
    d/dt p     = v
    d/dt w     = I_W^-1 sum_i [r_i]x f_i,   I_W = R_z I_B R_z^T
    d/dt v     = sum_i f_i / m - g e_z

A_c is nilpotent (A_c^3 = 0) and A_c^2 B_c = 0, so the matrix exponential is a
finite series and the discretisation below is exact, not approximated:

    A_d = I + A_c dt + A_c^2 dt^2 / 2,     B_d = B_c dt + A_c B_c dt^2 / 2.
"""

from __future__ import annotations

import numpy as np

N_STATE = 13
N_INPUT = 12


def rot_z(yaw: float) -> np.ndarray:
    """R_z(yaw) (3, 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def skew(r: np.ndarray) -> np.ndarray:
    """[r]x for r (..., 3) -> (..., 3, 3)."""
    r = np.asarray(r, dtype=float)
    out = np.zeros((*r.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -r[..., 2], r[..., 1]
    out[..., 1, 0], out[..., 1, 2] = r[..., 2], -r[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -r[..., 1], r[..., 0]
    return out


def continuous_a(yaw: float) -> np.ndarray:
    """A_c(psi) (13, 13) of eq. 7."""
    a = np.zeros((N_STATE, N_STATE))
    a[0:3, 6:9] = rot_z(yaw).T
    a[3:6, 9:12] = np.eye(3)
    a[11, 12] = -1.0
    return a


def continuous_b(r_W: np.ndarray, yaw: float, mass_kg: float, inertia_B: np.ndarray) -> np.ndarray:
    """B_c (..., 13, 12) of eq. 7.

    r_W: (..., 4, 3) moment arms from the COM to each foot, world frame.
    inertia_B: (3, 3) body-frame inertia about the COM.
    """
    r_W = np.asarray(r_W, dtype=float)
    rz = rot_z(yaw)
    inv_inertia_W = rz @ np.linalg.inv(inertia_B) @ rz.T
    lead = r_W.shape[:-2]
    b = np.zeros((*lead, N_STATE, N_INPUT))
    moment = inv_inertia_W @ skew(r_W)                                  # (..., 4, 3, 3)
    b[..., 6:9, :] = np.swapaxes(moment, -3, -2).reshape(*lead, 3, N_INPUT)
    b[..., 9:12, :] = np.tile(np.eye(3) / mass_kg, 4)
    return b


def discretise(a_c: np.ndarray, b_c: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH (eq. 8) of the SRBD pair; b_c may carry leading batch axes (..., 13, 12)."""
    a2 = a_c @ a_c
    a_d = np.eye(N_STATE) + a_c * dt + a2 * (dt * dt / 2.0)
    b_d = b_c * dt + (a_c @ b_c) * (dt * dt / 2.0)
    return a_d, b_d
