"""quad.methods.tuners: each tuner improves a known noisy quadratic in ln Q within its budget, stays in bounds,
and is deterministic given its seed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad.methods.tuners import make_tuner, minimise

Q_RANGE = (0.1, 100.0)
OPTIMUM = np.log(np.array([30, 30, 3, 70, 70, 50, 10, 10, 10, 7, 7, 1.0]))


def objective(seed: int):
    rng = np.random.default_rng(seed)
    seen: list[np.ndarray] = []

    def f(x: np.ndarray) -> np.ndarray:
        seen.append(x.copy())
        return np.sum((x - OPTIMUM) ** 2, axis=1) + rng.normal(0.0, 0.05, size=len(x))
    return f, seen


@pytest.mark.parametrize("name,budget", [("random", 60), ("cmaes", 120), ("bo", 30)])
def test_tuner_improves_a_noisy_quadratic_and_stays_in_bounds(name, budget):
    f, seen = objective(0)
    tuner = make_tuner(name, budget=budget, q_range=Q_RANGE, seed=1, batch=8, population=11, sigma=1.15,
                       startup=10)
    curve = minimise(tuner, f)
    points = np.vstack(seen)
    assert len(curve) == budget == len(points)
    assert np.all(points >= math.log(0.1) - 1e-12) and np.all(points <= math.log(100.0) + 1e-12)
    centre = np.full(12, (math.log(0.1) + math.log(100.0)) / 2)
    start = float(np.sum((centre - OPTIMUM) ** 2))
    best_q, best = tuner.best()
    assert best_q.shape == (12,)
    assert best == curve[-1] and best < curve[0]
    assert best < 0.6 * start, (name, best, start)        # well below the value at the centre of the box
    assert np.all(np.diff(curve) <= 0)


@pytest.mark.parametrize("name", ["random", "cmaes", "bo"])
def test_tuner_is_deterministic_given_its_seed(name):
    runs = []
    for _ in range(2):
        f, seen = objective(0)
        minimise(make_tuner(name, budget=25, q_range=Q_RANGE, seed=3, startup=5), f)
        runs.append(np.vstack(seen))
    assert np.array_equal(runs[0], runs[1])


def test_unknown_tuner_and_zero_budget_are_errors():
    with pytest.raises(ValueError, match="'grid' is not one of"):
        make_tuner("grid", budget=5, q_range=Q_RANGE, seed=0)
    with pytest.raises(ValueError, match="budget: 0"):
        make_tuner("random", budget=0, q_range=Q_RANGE, seed=0)
