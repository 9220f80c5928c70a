"""The state estimator: a linear Kalman filter over the base and the feet, world frame, the kind the
open quadruped controllers run between their sensors and the MPC (MIT Cheetah's position-velocity
estimator, legged_control's linear filter); written here, compiled.

State x (18,): base position p (3), base velocity v (3), the four feet's positions (4 x 3, LEG_NAMES
order). Orientation and angular rate are the IMU's, not estimated here.

- Predict, every tick of dt: p += v dt, v += a_W dt, feet still; a_W = R_WB a_B + g the IMU's
  specific force turned into the world frame with gravity added back. Process noise: position,
  velocity (accel_noise x dt), each foot (a standing foot's slip, a swinging foot's motion).
- Correct, for each foot (28 scalar measurements): its position relative to the base from leg
  kinematics, r_W = p_foot - p (3); its velocity relative to the base, dr_W, which a standing foot
  makes -v (3); its height, estimation.stance_foot_height_m above the ground plane z = 0 (1). A
  foot's trust in [0, 1] (quad.estimation.sensed: the gait's stance, ramped at its ends) sets its
  noises: a swinging foot's (trust 0) are the standing foot's times swing_noise_scale.

The measurements are taken one scalar at a time (R is diagonal, so this equals the batch update
of quad.reference.estimation, the textbook form it is tested against): no matrix inverse, and the
covariance update P -= u u^T / s keeps P symmetric bit for bit. Its only inputs are the contact
sequence, dt and the noises: hypothesis tests it symmetric and positive definite for any of them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quad.config.sensing import EstimationConfig
from quad.control import layout

N_STATE = 18
N_MEASUREMENTS = 28

NOISE: layout.Table = (
    ("position_var", ()), ("velocity_var", ()), ("stance_foot_var", ()), ("swing_foot_var", ()),
    ("kin_position_var", ()), ("kin_velocity_var", ()), ("kin_velocity_z_var", ()), ("height_var", ()),
    ("swing_scale_var", ()),
)
"""The filter's variances (quad.control.layout table): process noise per tick of the base
position, velocity, a standing and a swinging foot; measurement noise of a foot's kinematic
position, horizontal and vertical velocity, and height; the factor on a swing foot's measurement variances."""

FILTER: layout.Table = (("x", (N_STATE,)), ("P", (N_STATE, N_STATE)))
"""The filter's state: estimate x (18,) and covariance P (18, 18)."""


def noise_record(cfg: EstimationConfig, tick_s: float) -> np.ndarray:
    """The (1,) NOISE record of estimation's sigmas: squared, the acceleration's times the tick."""
    return layout.filled(NOISE, {
        "position_var": cfg.position_noise_m ** 2, "velocity_var": (cfg.accel_noise_mps2 * tick_s) ** 2,
        "stance_foot_var": cfg.stance_foot_noise_m ** 2, "swing_foot_var": cfg.swing_foot_noise_m ** 2,
        "kin_position_var": cfg.kinematic_position_noise_m ** 2,
        "kin_velocity_var": cfg.kinematic_velocity_noise_mps ** 2,
        "kin_velocity_z_var": cfg.kinematic_velocity_z_noise_mps ** 2, "height_var": cfg.foot_height_noise_m ** 2,
        "swing_scale_var": cfg.swing_noise_scale ** 2})


def initial_filter(p_base_W: np.ndarray, v_base_W: np.ndarray, p_foot_W: np.ndarray,
                   cfg: EstimationConfig) -> np.ndarray:
    """A (1,) FILTER record at the given base position (3,), velocity (3,) and feet (4, 3), with
    estimation's initial uncertainty on the diagonal."""
    P = np.zeros((N_STATE, N_STATE))
    pos_var, vel_var = cfg.initial_position_std_m ** 2, cfg.initial_velocity_std_mps ** 2
    for i in range(N_STATE):
        P[i, i] = vel_var if 3 <= i < 6 else pos_var
    x = np.concatenate([np.asarray(p_base_W, float), np.asarray(v_base_W, float), np.asarray(p_foot_W, float).ravel()])
    return layout.filled(FILTER, {"x": x, "P": P})


@njit(cache=True)
def predict(filt, a_W, dt, trust, noise):
    """x, P of ``filt`` ((1,) FILTER) one tick of ``dt`` s ahead under the world-frame base
    acceleration ``a_W`` (3,); trust (4,) in [0, 1]: 1 for a foot trusted as standing, 0 for a
    swinging one (a foot's process noise goes linearly between the two)."""
    f, nz = filt[0], noise[0]
    x, P = f.x, f.P
    for a in range(3):
        x[a] += x[3 + a] * dt
        x[3 + a] += a_W[a] * dt
    # P = A P A^T with A = I + dt E (E: position rows take the velocity): rows, then columns, then
    # the upper triangle mirrored (both orders round alike only on the diagonal).
    n = P.shape[0]
    for a in range(3):
        for j in range(n):
            P[a, j] += dt * P[3 + a, j]
    for i in range(n):
        for a in range(3):
            P[i, a] += dt * P[i, 3 + a]
    for i in range(n):
        for j in range(i + 1, n):
            P[j, i] = P[i, j]
    for a in range(3):
        P[a, a] += nz.position_var
        P[3 + a, 3 + a] += nz.velocity_var
    for leg in range(4):
        var = trust[leg] * nz.stance_foot_var + (1.0 - trust[leg]) * nz.swing_foot_var
        for a in range(3):
            k = 6 + 3 * leg + a
            P[k, k] += var


@njit(cache=True)
def _scalar_update(x, P, j, k, z, r, u):
    """Measurement z of x[j] - x[k] (k < 0: of x[j]) with variance r; u (n,) scratch."""
    n = x.size
    for i in range(n):
        u[i] = P[i, j] - P[i, k] if k >= 0 else P[i, j]
    pred = x[j] - x[k] if k >= 0 else x[j]
    s = (u[j] - u[k] if k >= 0 else u[j]) + r
    gain = (z - pred) / s
    for i in range(n):
        x[i] += u[i] * gain
    for i in range(n):
        ui = u[i] / s
        for m in range(i, n):
            P[i, m] -= ui * u[m]
        for m in range(i + 1, n):
            P[m, i] = P[i, m]


@njit(cache=True)
def measurement_scale(trust, swing_scale_var):
    """The factor on a foot's measurement variances at trust in [0, 1]: its sigma goes linearly
    from the swing foot's (x swing_noise_scale, trust 0) to the standing foot's (trust 1)."""
    sigma_scale = 1.0 + (math.sqrt(swing_scale_var) - 1.0) * (1.0 - trust)
    return sigma_scale * sigma_scale


@njit(cache=True)
def correct(filt, r_W, dr_W, trust, foot_height_m, noise):
    """Correct ``filt`` with the feet's kinematics: r_W (4, 3) foot positions relative to the base,
    dr_W (4, 3) their velocities relative to the base (world axes), trust (4,) as in predict;
    foot_height_m the height of a standing foot's point above the ground."""
    f, nz = filt[0], noise[0]
    x, P = f.x, f.P
    u = np.empty(x.size)
    for leg in range(4):
        scale = measurement_scale(trust[leg], nz.swing_scale_var)
        foot = 6 + 3 * leg
        for a in range(3):
            _scalar_update(x, P, foot + a, a, r_W[leg, a], nz.kin_position_var * scale, u)
        for a in range(3):
            var = nz.kin_velocity_z_var if a == 2 else nz.kin_velocity_var
            _scalar_update(x, P, 3 + a, -1, -dr_W[leg, a], var * scale, u)
        _scalar_update(x, P, foot + 2, -1, foot_height_m, nz.height_var * scale, u)


@njit(cache=True)
def filter_step(filt, R_WB, accel_B, gravity_W, r_W, dr_W, trust, dt, foot_height_m, noise):
    """One tick: predict with the IMU's specific force accel_B (3,) (trunk frame) turned into the
    world by R_WB (3, 3) plus gravity_W (3,), then correct with the feet (see correct)."""
    a_W = np.empty(3)
    for i in range(3):
        acc = gravity_W[i]
        for j in range(3):
            acc += R_WB[i, j] * accel_B[j]
        a_W[i] = acc
    predict(filt, a_W, dt, trust, noise)
    correct(filt, r_W, dr_W, trust, foot_height_m, noise)
