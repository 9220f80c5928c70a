"""The state estimator of quad.estimation.kalman written as the textbook Kalman filter (tests only):
the model matrices built whole, one batch update with the gain from a matrix solve and the
covariance in Joseph form. quad.estimation.kalman takes the 28 measurements one scalar at a time
instead; with a diagonal measurement noise the two are the same filter."""

from __future__ import annotations

import numpy as np

from quad.estimation.kalman import N_MEASUREMENTS, N_STATE


def model_matrices(dt: float, trust: np.ndarray, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                               np.ndarray]:
    """(A (18, 18), Q (18, 18), H (28, 18), R (28, 28)) of one tick; noise the (1,) NOISE record."""
    nz = noise[0]
    A = np.eye(N_STATE)
    A[0:3, 3:6] = dt * np.eye(3)
    q = np.empty(N_STATE)
    q[0:3], q[3:6] = nz["position_var"], nz["velocity_var"]
    H = np.zeros((N_MEASUREMENTS, N_STATE))
    r = np.empty(N_MEASUREMENTS)
    for leg in range(4):
        t = trust[leg]
        q[6 + 3 * leg:9 + 3 * leg] = t * nz["stance_foot_var"] + (1.0 - t) * nz["swing_foot_var"]
        scale = (1.0 + (np.sqrt(nz["swing_scale_var"]) - 1.0) * (1.0 - t)) ** 2
        row = 7 * leg
        for a in range(3):
            H[row + a, 6 + 3 * leg + a], H[row + a, a] = 1.0, -1.0     # foot minus base
            H[row + 3 + a, 3 + a] = 1.0                                # base velocity
        H[row + 6, 6 + 3 * leg + 2] = 1.0                              # foot height
        r[row:row + 3] = nz["kin_position_var"] * scale
        r[row + 3:row + 5] = nz["kin_velocity_var"] * scale
        r[row + 5] = nz["kin_velocity_z_var"] * scale
        r[row + 6] = nz["height_var"] * scale
    return A, np.diag(q), H, np.diag(r)


def measurements(r_W: np.ndarray, dr_W: np.ndarray, foot_height_m: float) -> np.ndarray:
    """z (28,) in the rows of H: per foot its relative position, minus its relative velocity, its height."""
    z = np.empty(N_MEASUREMENTS)
    for leg in range(4):
        row = 7 * leg
        z[row:row + 3] = r_W[leg]
        z[row + 3:row + 6] = -dr_W[leg]
        z[row + 6] = foot_height_m
    return z


def filter_step_reference(x: np.ndarray, P: np.ndarray, R_WB: np.ndarray, accel_B: np.ndarray,
                          gravity_W: np.ndarray, r_W: np.ndarray, dr_W: np.ndarray, trust: np.ndarray, dt: float,
                          foot_height_m: float, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """quad.estimation.kalman.filter_step as (x (18,), P (18, 18)) -> new (x, P), new arrays."""
    A, Q, H, R = model_matrices(dt, trust, noise)
    B = np.zeros((N_STATE, 3))
    B[3:6] = dt * np.eye(3)
    x = A @ x + B @ (R_WB @ accel_B + gravity_W)
    P = A @ P @ A.T + Q
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T
    x = x + K @ (measurements(r_W, dr_W, foot_height_m) - H @ x)
    I_KH = np.eye(N_STATE) - K @ H
    P = I_KH @ P @ I_KH.T + K @ R @ K.T
    return x, P
