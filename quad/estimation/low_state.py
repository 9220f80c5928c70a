"""The sensor record: what a Go2's low-level state carries (Unitree SDK2's ``LowState_``), one per
control tick, and nothing else. It is the only thing that crosses from the robot, or from the
simulator (quad.sim.sensors), into the controller when ``estimation.mode`` is ``estimator``.

Fields (quad.control.layout table, one packed record):

- ``imu_quaternion`` (4,) w, x, y, z: the IMU's own orientation estimate, trunk to world;
- ``imu_gyroscope_radps`` (3,) angular rate, trunk frame;
- ``imu_accelerometer_mps2`` (3,) specific force (acceleration minus gravity), trunk frame;
- ``q_rad``, ``dq_radps``, ``tau_est_Nm`` (12,) joint angles, velocities and estimated torques,
  legs in LEG_NAMES order (FL, FR, RL, RR), hip/thigh/calf within a leg (the DDS bridge maps
  Unitree's FR, FL, RR, RL motor order);
- ``foot_force_N`` (4,) the foot force sensors, in newtons (a robot's raw counts are scaled by
  its bridge);
- ``tick`` () the record's counter, in control ticks.

``LowState_``'s other fields (motor temperatures, battery, the IMU's rpy, wireless remote) carry
nothing the controller reads.
"""

from __future__ import annotations

import numpy as np

from quad.control import layout
from quad.control.layout import INT

LOW_STATE: layout.Table = (
    ("imu_quaternion", (4,)), ("imu_gyroscope_radps", (3,)), ("imu_accelerometer_mps2", (3,)), ("q_rad", (12,)),
    ("dq_radps", (12,)), ("tau_est_Nm", (12,)), ("foot_force_N", (4,)), ("tick", (), INT),
)


def new_low_state() -> np.ndarray:
    """A zeroed (1,) LowState record, identity orientation."""
    record = layout.new_record(LOW_STATE)
    record["imu_quaternion"][0, 0] = 1.0
    return record


def quat_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (4,) w, x, y, z (normalised first)."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=float) / np.linalg.norm(quat_wxyz)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
