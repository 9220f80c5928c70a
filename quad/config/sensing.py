"""The params sections of the sensor boundary (docs/estimation.md): what the controller is told of
the robot (``estimation``: the true state, or a state estimate from sensor records), how the
simulated sensors err (``sensors``), and how late a record and a command arrive (``latency``).

``estimation.mode: truth`` is the study as it was: the controller reads the simulator's state and
none of these sections changes a rollout (they are left out of its fingerprint).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from quad.config.fields import param


@dataclasses.dataclass(frozen=True)
class EstimationConfig:
    """The state estimator (quad.estimation.kalman): a linear Kalman filter over the base position and
    velocity and the four feet's positions (world frame), driven by the IMU's acceleration and
    corrected by the stance feet's kinematics; orientation and angular rate from the IMU."""

    mode: Literal["truth", "estimator"] = param(
        "-", doc="truth: the simulator's state (the study as it was); estimator: sensor records and the filter")
    contact: Literal["schedule", "schedule_and_force"] = param(
        "-", doc="which feet the filter trusts as standing: the gait's, or the gait's that also press a foot sensor")
    contact_force_N: float = param("N", 0.0, 500.0, "a foot sensor above this reads as contact")
    contact_ramp: float = param("-", 0.0, 0.5, "fraction of a stance, at each end, over which a foot's trust ramps")
    stance_foot_height_m: float = param("m", 0.0, 0.2, "a standing foot's site above the ground")
    accel_noise_mps2: float = param("m/s^2", 1e-4, 100.0, "process noise of the base acceleration (1 sigma)")
    position_noise_m: float = param("m", 1e-6, 1.0, "process noise of the base position per tick (1 sigma)")
    stance_foot_noise_m: float = param("m", 1e-6, 1.0, "process noise of a standing foot per tick (1 sigma)")
    swing_foot_noise_m: float = param("m", 1e-6, 10.0, "process noise of a swinging foot per tick (1 sigma)")
    kinematic_position_noise_m: float = param("m", 1e-6, 1.0, "a foot's position from leg kinematics (1 sigma)")
    kinematic_velocity_noise_mps: float = param("m/s", 1e-6, 10.0, "a stance foot's zero horizontal velocity (1 sigma)")
    kinematic_velocity_z_noise_mps: float = param("m/s", 1e-6, 10.0, "its zero vertical velocity (1 sigma)")
    foot_height_noise_m: float = param("m", 1e-6, 1.0, "a stance foot's height on the ground (1 sigma)")
    swing_noise_scale: float = param("-", 1.0, 1e8, "the three measurement noises of a swing foot, multiplied")
    initial_position_std_m: float = param("m", 1e-6, 10.0, "the filter's initial uncertainty of every position")
    initial_velocity_std_mps: float = param("m/s", 1e-6, 10.0, "and of the base velocity")


@dataclasses.dataclass(frozen=True)
class SensorsConfig:
    """The simulated sensors (quad.sim.sensors), one reading per control tick. Noise densities are
    continuous (per square root of a hertz); a reading's sigma is the density over the square root
    of the tick. Figures and their sources: docs/estimation.md."""

    gyro_noise_radps_per_sqrthz: float = param("rad/s/sqrt(Hz)", 0.0, 0.1, "gyroscope white noise density")
    gyro_bias_std_radps: float = param("rad/s", 0.0, 1.0, "gyroscope bias at the start (1 sigma, per axis)")
    gyro_bias_walk_radps_per_sqrts: float = param("rad/s/sqrt(s)", 0.0, 0.1, "gyroscope bias random walk")
    accel_noise_mps2_per_sqrthz: float = param("m/s^2/sqrt(Hz)", 0.0, 1.0, "accelerometer white noise density")
    accel_bias_std_mps2: float = param("m/s^2", 0.0, 5.0, "accelerometer bias at the start (1 sigma, per axis)")
    accel_bias_walk_mps2_per_sqrts: float = param("m/s^2/sqrt(s)", 0.0, 1.0, "accelerometer bias random walk")
    imu_tilt_noise_rad: float = param("rad", 0.0, 0.2, "white noise of the IMU's roll and pitch (1 sigma)")
    imu_yaw_drift: bool = param("-", doc="the IMU's yaw integrates the gyroscope's z bias (no magnetometer)")
    encoder_resolution_rad: float = param("rad", 0.0, 0.1, "joint angle quantisation step (0: none)")
    joint_velocity_noise_radps: float = param("rad/s", 0.0, 10.0, "joint velocity white noise (1 sigma)")
    joint_torque_noise_Nm: float = param("N m", 0.0, 10.0, "estimated joint torque white noise (1 sigma)")
    foot_force_noise_N: float = param("N", 0.0, 100.0, "foot force sensor white noise (1 sigma)")
    foot_force_offset_N: float = param("N", 0.0, 100.0, "foot force zero offset, drawn per foot in +-this")
    motor_no_load_speed_radps: tuple[float, ...] = param(
        "rad/s", 1.0, 1000.0, "no-load speed of the hip, thigh and calf motors (the torque-speed line)", length=3)


@dataclasses.dataclass(frozen=True)
class LatencyConfig:
    """Delays, served in whole control ticks (rounded to the nearest): a sensor record reaches the
    controller ``sensor_ms`` after it was measured, a torque command reaches the motors ``motor_ms``
    after it was computed. Their sum must stay below the MPC's horizon."""

    sensor_ms: float = param("ms", 0.0, 1000.0, "from the sensors to the controller")
    motor_ms: float = param("ms", 0.0, 1000.0, "from the controller to the motors")
