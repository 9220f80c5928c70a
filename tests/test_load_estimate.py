"""The online payload estimate on a synthetic vertical-dynamics trace with known load steps."""

from __future__ import annotations

import numpy as np
import pytest

from quad.reference.plain import estimate_trace
from quad.sim.load_estimate import G_MPS2, LoadEstimator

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


def _reference(force, accel, *, window: int, tau_s: float) -> np.ndarray:
    """The module docstring's estimate written plainly: 0 until the first full window, then the
    window's mean force over (g + its mean acceleration) less the robot's mass, low-passed with
    the exact discrete first-order filter of time constant tau_s."""
    alpha = 1.0 - np.exp(-TICK_S / tau_s)
    out, estimate = np.zeros(len(force)), 0.0
    for k in range(window - 1, len(force)):
        raw = force[k - window + 1:k + 1].mean() / (G_MPS2 + accel[k - window + 1:k + 1].mean()) - M_KG
        estimate += alpha * (raw - estimate)
        out[k] = estimate
    return out


@pytest.mark.parametrize(("window", "tau_s"), [(CYCLE_TICKS, 0.1), (CYCLE_TICKS, 0.5), (13, 0.02)])
def test_the_estimator_is_the_windowed_mean_then_a_low_pass_of_time_constant_tau(window, tau_s):
    _, force, accel, _ = _trace([(0.5, 5.0), (1.5, 2.5)], 2.5, seed=4)
    est = estimate_trace(force, accel, robot_mass_kg=M_KG, window_ticks=window, tau_s=tau_s, tick_s=TICK_S)
    np.testing.assert_allclose(est, _reference(force, accel, window=window, tau_s=tau_s), rtol=1e-9, atol=1e-9)


def test_after_the_window_the_step_rises_by_1_minus_1_over_e_in_one_time_constant():
    """A clean step (no ripple, no noise) of 10 kg: the raw estimate is 10 kg one window later; tau
    later the low-pass stands at 1 - 1/e of it (so a filter made faster or slower fails here)."""
    n, window, tau_s = 2000, CYCLE_TICKS, 0.1
    payload = np.where(np.arange(n) >= 200, 10.0, 0.0)
    est = estimate_trace((M_KG + payload) * G_MPS2, np.zeros(n), robot_mass_kg=M_KG, window_ticks=window,
                         tau_s=tau_s, tick_s=TICK_S)
    full = 200 + window - 1                                      # the first tick whose window is all loaded
    at_tau = full + round(tau_s / TICK_S)
    rise_before = est[full]                                       # what leaked in during the window's ramp
    assert abs((est[at_tau] - rise_before) / (10.0 - rise_before) - (1 - np.exp(-1))) < 0.01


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
