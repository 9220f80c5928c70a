"""quad.compare.stats: bootstrap CIs cover a known mean at about their nominal rate, and are deterministic."""

from __future__ import annotations

import numpy as np
import pytest

from quad.compare.stats import Interval, ci_counts, grid_ci, node_ci, reduction_pct


@pytest.mark.parametrize("n_seeds", [3, 4, 5, 7, 10, 30])
def test_node_ci_covers_a_known_mean_at_close_to_95_percent(n_seeds):
    """2000 independent "nodes", each with n paired seeds of a normal difference of mean 0.3: the
    stages pair 3 to 10 seeds, where the small-sample widening decides the coverage (without it, or
    with its sqrt(n / (n - 1)) inverted, 3 seeds cover 90 % and 10 seeds 93 %)."""
    rng = np.random.default_rng(1)
    diff = 0.3 + rng.normal(0.0, 1.0, size=(2000, n_seeds))
    ci = node_ci(diff)
    coverage = np.mean((ci.lo <= 0.3) & (ci.hi >= 0.3))
    assert 0.935 <= coverage <= 0.97, coverage
    assert np.all(ci.lo <= ci.mean) and np.all(ci.mean <= ci.hi)


def test_grid_ci_covers_the_grand_mean_at_close_to_95_percent():
    # Node effects ~ N(0.5, 0.4), seed noise ~ N(0, 1): the grid mean's CI covers 0.5.
    rng = np.random.default_rng(2)
    hits = 0
    trials = 200
    for _ in range(trials):
        diff = rng.normal(0.5, 0.4, size=(40, 1)) + rng.normal(0.0, 1.0, size=(40, 10))
        ci = grid_ci(diff, resamples=500)
        hits += ci.lo <= 0.5 <= ci.hi
    assert 0.90 <= hits / trials <= 0.99, hits / trials


def test_same_data_same_interval_and_seed_changes_it():
    diff = np.random.default_rng(3).normal(size=(5, 10))
    a, b = node_ci(diff), node_ci(diff)
    assert np.array_equal(a.lo, b.lo) and np.array_equal(a.hi, b.hi)
    assert grid_ci(diff) == grid_ci(diff)
    assert not np.array_equal(node_ci(diff, seed=1).lo, a.lo)


def test_counts_and_errors():
    ci = Interval(np.zeros(4), np.array([0.1, -2.0, -1.0, 0.0]), np.array([1.0, -0.5, 1.0, 0.0]))
    assert ci_counts(ci) == {"above": 1, "below": 1, "straddling": 2}
    assert reduction_pct(np.array([2.0, 4.0]), np.array([1.0, 5.0])).tolist() == [50.0, -25.0]
    with pytest.raises(ValueError, match="diff: contains NaN"):
        node_ci(np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match="shape"):
        reduction_pct(np.zeros(2), np.zeros(3))
