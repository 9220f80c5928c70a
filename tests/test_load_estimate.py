"""The online payload estimate on a synthetic vertical-dynamics trace with known load steps."""

from __future__ import annotations

import numpy as np
import pytest

from quad.sim.load_estimate import G_MPS2, LoadEstimator, estimate_trace

TICK_S = 0.0018
CYCLE_TICKS = 130                       # one Go2 trot cycle: 10 MPC steps of 13 ticks (0.234 s)
M_KG = 15.0


def _trace(steps: list[tuple[float, float]], duration_s: float, seed: int = 0):
    """(t, f_z, a_z, payload): a trotting robot's vertical force balance with the payload stepping to
    kg at each (time, kg); the trunk bobs at twice the gait frequency, the feet's sum ripples with it,
    sinks briefly after a step (a damped oscillation), and both carry sensor noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(duration_s / TICK_S)) * TICK_S
    payload = np.zeros_like(t)
    accel = 0.8 * np.sin(2 * np.pi * 2 * t / (CYCLE_TICKS * TICK_S))             # bobbing, m/s^2
    for t0, kg in steps:
        payload[t >= t0] = kg
        after = np.clip(t - t0, 0.0, None)
        accel += np.where(t >= t0, -0.3 * kg / 10 * np.exp(-after / 0.15) * np.cos(2 * np.pi * after / 0.3), 0.0)
    force = (M_KG + payload) * (G_MPS2 + accel)
    force += 12.0 * np.sin(2 * np.pi * t / (CYCLE_TICKS * TICK_S) + 0.4)         # pair swaps, once a cycle
    return t, force + rng.normal(0, 5.0, t.size), accel + rng.normal(0, 0.2, t.size), payload


def _estimate(force, accel):
    return estimate_trace(force, accel, robot_mass_kg=M_KG, window_ticks=CYCLE_TICKS, tau_s=0.1, tick_s=TICK_S)


@pytest.mark.parametrize("kg", [0.0, 2.5, 5.0, 7.5, 10.0])
def test_the_estimate_settles_within_a_second_of_a_step_to_within_half_a_kilogram(kg):
    t, force, accel, _ = _trace([(2.0, kg)], 5.0)
    est = _estimate(force, accel)
    settled = (t >= 3.0)
    assert np.abs(est[settled] - kg).max() < 0.5
    assert abs(est[t >= 4.0].mean() - kg) < 0.1                                  # bias
    before = (t > 1.0) & (t < 2.0)
    assert np.abs(est[before]).max() < 0.5                                      # nothing seen before the step


def test_removal_and_a_second_step_are_followed_too():
    t, force, accel, _ = _trace([(1.0, 7.5), (3.0, 0.0)], 5.0)
    est = _estimate(force, accel)
    assert abs(est[(t > 2.0) & (t < 3.0)].mean() - 7.5) < 0.2
    assert np.abs(est[t >= 4.0]).max() < 0.5


def test_the_window_rejects_the_gait_ripple_the_low_pass_alone_does_not():
    t, force, accel, _ = _trace([], 4.0)
    windowed = _estimate(force, accel)
    one_tick = estimate_trace(force, accel, robot_mass_kg=M_KG, window_ticks=1, tau_s=0.1, tick_s=TICK_S)
    assert np.abs(windowed[t > 1.0]).max() < 0.3 < np.abs(one_tick[t > 1.0]).max()


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="need mass > 0"):
        LoadEstimator(robot_mass_kg=0.0, window_ticks=10, tau_s=0.1, tick_s=TICK_S)
    assert LoadEstimator(robot_mass_kg=1.0, window_ticks=3, tau_s=0.1, tick_s=TICK_S).update(9.81, 0.0) == 0.0
