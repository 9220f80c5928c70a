"""The simulated robot's sensors, delays and motors: what a rollout under ``estimation.mode:
estimator`` gives the controller (a LowState record, quad.estimation.low_state) and how the
controller's torques reach the joints. Figures and their sources: docs/estimation.md.

Every reading is taken once per control tick, after the tick's physics, from the simulator's true
state:

- gyroscope: the trunk's angular rate (MuJoCo's free joint, trunk frame), plus a bias (drawn at the
  start, then a random walk) and white noise;
- accelerometer: the trunk origin's specific force in the trunk frame, R^T (a_W - g), with a_W the
  change of the free joint's world velocity over the tick (the average acceleration of the tick, as
  an IMU's filtered output is), plus a bias and white noise;
- the IMU's orientation: the true one, turned about the world z by the integral of the gyroscope's
  z bias (its yaw drifts: there is no magnetometer) and about the trunk's x and y by white noise
  (roll and pitch are held to gravity, so they do not drift);
- joints: angles quantised to the encoder's step, velocities and estimated torques with white noise;
- foot force sensors: each leg's vertical ground force (quad.sim.foot_force), a zero offset drawn
  per foot, white noise.

Delays (:class:`DelayLine`) are whole ticks (Params.latency_ticks). The motors follow a torque-speed
line: a motor turning at omega in the direction of its torque gives at most
tau_max (1 - |omega| / omega_0), braking it gives tau_max.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from quad.config import Params
from quad.estimation.low_state import new_low_state, quat_to_matrix
from quad.robot.model import Robot
from quad.sim.foot_force import leg_forces_z_N, leg_of_geom

SENSOR_STREAM = 0x5E45
"""The key of the sensors' random stream beside a rollout's seed (quad.sim.disturbance's push has its own)."""


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a b of quaternions (4,) w, x, y, z."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def axis_angle_quat(axis_angle: np.ndarray) -> np.ndarray:
    """The quaternion (4,) of a rotation vector (3,), rad."""
    angle = float(np.linalg.norm(axis_angle))
    if angle == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * np.asarray(axis_angle) / angle])


class Sensors:
    """The sensors of one rollout (seeded by the rollout's seed): :meth:`read` fills a LowState record."""

    def __init__(self, params: Params, robot: Robot, data: mujoco.MjData, *, seed: int):
        s = params.sensors
        self.cfg, self.robot, self.data = s, robot, data
        self.tick_s = params.sim.control_tick_s
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, SENSOR_STREAM]))
        self.gyro_bias = self.rng.normal(0.0, s.gyro_bias_std_radps, 3)
        self.accel_bias = self.rng.normal(0.0, s.accel_bias_std_mps2, 3)
        self.force_offset = self.rng.uniform(-s.foot_force_offset_N, s.foot_force_offset_N, 4)
        self.yaw_error_rad = 0.0
        self.gyro_sigma = s.gyro_noise_radps_per_sqrthz / math.sqrt(self.tick_s)
        self.accel_sigma = s.accel_noise_mps2_per_sqrthz / math.sqrt(self.tick_s)
        self.gravity_W = np.array(robot.model.opt.gravity, dtype=float)
        self.leg_of = leg_of_geom(robot)
        self._forces = np.zeros(4)
        self._qp, self._dv = robot.free_qpos, robot.free_dof
        self._joints_qpos, self._joints_dof = robot.qpos_idx.ravel(), robot.dof_idx.ravel()
        self._actuators = robot.actuator_idx.ravel()
        self.v_prev_W = data.qvel[self._dv:self._dv + 3].copy()

    def read(self, tick: int, out: np.ndarray | None = None) -> np.ndarray:
        """The (1,) LowState record of the robot as it is now (after the tick's physics), ``out`` or new."""
        s, d, rng = self.cfg, self.data, self.rng
        rec = new_low_state() if out is None else out
        r = rec[0]
        quat = d.qpos[self._qp + 3:self._qp + 7]
        R_WB = quat_to_matrix(quat)
        v_W = d.qvel[self._dv:self._dv + 3]
        a_W = (v_W - self.v_prev_W) / self.tick_s
        self.v_prev_W = v_W.copy()
        walk = math.sqrt(self.tick_s)
        self.gyro_bias += rng.normal(0.0, s.gyro_bias_walk_radps_per_sqrts * walk, 3)
        self.accel_bias += rng.normal(0.0, s.accel_bias_walk_mps2_per_sqrts * walk, 3)
        w_B = d.qvel[self._dv + 3:self._dv + 6]
        r["imu_gyroscope_radps"] = w_B + self.gyro_bias + rng.normal(0.0, self.gyro_sigma, 3)
        r["imu_accelerometer_mps2"] = (R_WB.T @ (a_W - self.gravity_W) + self.accel_bias
                                       + rng.normal(0.0, self.accel_sigma, 3))
        if s.imu_yaw_drift:
            self.yaw_error_rad += self.gyro_bias[2] * self.tick_s
        tilt = np.array([*rng.normal(0.0, s.imu_tilt_noise_rad, 2), 0.0])
        q_imu = quat_multiply(axis_angle_quat(np.array([0.0, 0.0, self.yaw_error_rad])),
                              quat_multiply(quat, axis_angle_quat(tilt)))
        r["imu_quaternion"] = q_imu / np.linalg.norm(q_imu)
        q = d.qpos[self._joints_qpos]
        step = s.encoder_resolution_rad
        r["q_rad"] = np.round(q / step) * step if step > 0 else q
        r["dq_radps"] = d.qvel[self._joints_dof] + rng.normal(0.0, s.joint_velocity_noise_radps, 12)
        r["tau_est_Nm"] = d.actuator_force[self._actuators] + rng.normal(0.0, s.joint_torque_noise_Nm, 12)
        leg_forces_z_N(self.robot.model, d, self.leg_of, self._forces)
        r["foot_force_N"] = self._forces + self.force_offset + rng.normal(0.0, s.foot_force_noise_N, 4)
        r["tick"] = tick
        return rec


class DelayLine:
    """A fixed delay of ``ticks`` control ticks: ``push(x)`` stores x and returns the item pushed
    ``ticks`` pushes before (the first item until there is one that old). Items are copied."""

    def __init__(self, ticks: int):
        if ticks < 0:
            raise ValueError(f"DelayLine: ticks must be >= 0, got {ticks}")
        self.ticks = ticks
        self._items: list[np.ndarray] = []

    def push(self, item: np.ndarray) -> np.ndarray:
        self._items.append(item.copy())
        if len(self._items) > self.ticks + 1:
            self._items.pop(0)
        return self._items[0]


def torque_speed_limited(tau_Nm: np.ndarray, omega_radps: np.ndarray, tau_max_Nm: np.ndarray,
                         no_load_speed_radps: np.ndarray) -> np.ndarray:
    """tau_Nm (12,) within each motor's torque-speed line at its speed omega (12,): driving (torque
    and speed of one sign) at most tau_max (1 - |omega| / omega_0), floored at 0; braking tau_max."""
    driving = tau_Nm * omega_radps > 0
    available = np.where(driving, tau_max_Nm * np.clip(1.0 - np.abs(omega_radps) / no_load_speed_radps, 0.0, 1.0),
                         tau_max_Nm)
    return np.clip(tau_Nm, -available, available)
