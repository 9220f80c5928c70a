"""An online estimate of the payload from the vertical force balance of the robot (load adaptation).

Newton in z for the whole robot: the feet's normal forces sum to (M + m) (g + a_z), with M the
robot's own mass, m the payload and a_z the vertical acceleration of the centre of mass. What a
robot measures: the sum of the feet's vertical forces f_z (foot force sensors; in simulation the
contact forces) and a_z (the trunk's, from the IMU: the legs' own accelerations are the error).
Both ripple with the gait (the feet's forces swap between pairs, the trunk bobs), and that ripple
averages out over a whole gait cycle, so the estimate is

    m_raw(t) = mean f_z over the last cycle / (g + mean a_z over the last cycle) - M

(moving sums over ``window_ticks`` ticks: exact rejection of anything periodic in one cycle),
followed by a first-order low-pass of time constant ``tau_s`` against what the window lets
through (non-periodic noise, a push). After a step in load, m_raw reaches the new value one window
later (a ramp over the window) and the low-pass adds about 4 tau to 2 %: with the Go2's 0.234 s
cycle and tau 0.1 s, about 0.65 s (tests/test_load_estimate.py measures it on a synthetic trace).
Before the first full window the estimate is 0 (the nominal robot).
"""

from __future__ import annotations

import math

import numpy as np

G_MPS2 = 9.81


class LoadEstimator:
    """Payload estimate in kg, updated once per control tick with the measured sum of the feet's
    vertical forces (N) and the trunk's vertical acceleration (m/s^2)."""

    def __init__(self, *, robot_mass_kg: float, window_ticks: int, tau_s: float, tick_s: float,
                 g_mps2: float = G_MPS2):
        if robot_mass_kg <= 0 or window_ticks < 1 or tau_s < 0 or tick_s <= 0:
            raise ValueError(f"load estimator: mass {robot_mass_kg!r} kg, window {window_ticks!r} ticks, tau "
                             f"{tau_s!r} s, tick {tick_s!r} s (need mass > 0, window >= 1, tau >= 0, tick > 0)")
        self.robot_mass_kg, self.g = float(robot_mass_kg), float(g_mps2)
        self.alpha = 1.0 if tau_s == 0 else 1.0 - math.exp(-tick_s / tau_s)
        self._force = np.zeros(window_ticks)
        self._accel = np.zeros(window_ticks)
        self._sum_force = self._sum_accel = 0.0
        self._count = 0
        self.estimate_kg = 0.0

    def update(self, force_z_N: float, accel_z_mps2: float) -> float:
        """Take one tick's measurement; the payload estimate (kg) after it."""
        i = self._count % self._force.size
        self._sum_force += force_z_N - self._force[i]
        self._sum_accel += accel_z_mps2 - self._accel[i]
        self._force[i], self._accel[i] = force_z_N, accel_z_mps2
        self._count += 1
        if self._count < self._force.size:
            return self.estimate_kg
        n = self._force.size
        raw = (self._sum_force / n) / max(self.g + self._sum_accel / n, 0.1 * self.g) - self.robot_mass_kg
        self.estimate_kg += self.alpha * (raw - self.estimate_kg)
        return self.estimate_kg
