"""Paired bootstrap confidence intervals for comparing methods (docs/methods.md, "Comparing methods").

The input is always a per-seed paired difference (or relative reduction) between two methods,
computed on the same seeds before any averaging:

- :func:`node_ci` takes ``diff`` (n_nodes, n_seeds) and gives each node's mean with a bootstrap CI
  over its seeds (one row is one node; a 1-D array is one node). With few seeds the plain
  percentile bootstrap is too narrow (10 seeds of a normal difference: 90 % coverage for a nominal
  95 %), so it is the *expanded* percentile bootstrap (Hesterberg 2015): the bootstrap means'
  deviations from the mean are widened by sqrt(n / (n - 1)) t_{n-1} / z, which restores the
  nominal coverage at small n (tested: 3 to 10 seeds, as the stages pair, and 30) and tends to the plain one as n grows;
- :func:`grid_ci` takes the same array and gives the CI of the grid mean, resampling nodes and,
  within each drawn node, its seeds (two-stage bootstrap);
- :func:`ci_counts` counts nodes whose CI lies wholly above 0, wholly below 0, or straddles 0.

Every function draws from ``np.random.default_rng(seed)`` with a fixed default seed, so the same
data give the same CI bit for bit (whatever the worker count that produced the data). NaN is not
allowed in ``diff`` (a missing rollout is an error upstream, not a value to skip).
"""

from __future__ import annotations

import dataclasses

import numpy as np

LEVEL = 0.95
RESAMPLES = 2000
SEED = 20260101


@dataclasses.dataclass(frozen=True)
class Interval:
    """A mean and its two-sided percentile bootstrap CI; arrays (n_nodes,) or floats."""

    mean: np.ndarray | float
    lo: np.ndarray | float
    hi: np.ndarray | float


def _checked(diff: np.ndarray) -> np.ndarray:
    d = np.asarray(diff, dtype=float)
    if d.ndim == 1:
        d = d[None, :]
    if d.ndim != 2 or d.shape[0] < 1 or d.shape[1] < 1:
        raise ValueError(f"diff: expected (n_nodes, n_seeds) with both >= 1, got shape {np.shape(diff)}")
    if not np.all(np.isfinite(d)):
        raise ValueError("diff: contains NaN or inf")
    return d


def _bounds(samples: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray]:
    alpha = (1.0 - level) / 2.0
    return np.quantile(samples, alpha, axis=-1), np.quantile(samples, 1.0 - alpha, axis=-1)


def node_ci(diff: np.ndarray, *, level: float = LEVEL, resamples: int = RESAMPLES, seed: int = SEED) -> Interval:
    """Per node: mean over seeds and its bootstrap CI. diff (n_nodes, n_seeds) or (n_seeds,).

    Returns arrays (n_nodes,) (a 1-D input gives arrays of length 1). With one seed the CI is the
    point itself (no spread can be estimated)."""
    d = _checked(diff)
    n_seeds = d.shape[1]
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, n_seeds, size=(resamples, n_seeds))          # the same draws for every node
    mean = d.mean(axis=1)
    samples = d[:, pick].mean(axis=2)                                   # (n_nodes, resamples)
    samples = mean[:, None] + expansion(n_seeds, level) * (samples - mean[:, None])
    lo, hi = _bounds(samples, level)
    return Interval(mean, lo, hi)


def expansion(n: int, level: float = LEVEL) -> float:
    """Widening factor of the expanded percentile bootstrap for n samples (1 for n < 2)."""
    if n < 2:
        return 1.0
    from scipy.stats import norm, t

    q = 1.0 - (1.0 - level) / 2.0
    return float(np.sqrt(n / (n - 1)) * t.ppf(q, n - 1) / norm.ppf(q))


def grid_ci(diff: np.ndarray, *, level: float = LEVEL, resamples: int = RESAMPLES, seed: int = SEED) -> Interval:
    """Grid mean (over nodes of the per-node seed means) and its two-stage bootstrap CI: each
    resample draws n_nodes nodes with replacement, then n_seeds seeds with replacement within each
    drawn node. diff (n_nodes, n_seeds). Returns floats."""
    d = _checked(diff)
    n_nodes, n_seeds = d.shape
    rng = np.random.default_rng(seed)
    nodes = rng.integers(0, n_nodes, size=(resamples, n_nodes))
    seeds = rng.integers(0, n_seeds, size=(resamples, n_nodes, n_seeds))
    samples = d[nodes[:, :, None], seeds].mean(axis=(1, 2))             # (resamples,)
    lo, hi = _bounds(samples, level)
    return Interval(float(d.mean()), float(lo), float(hi))


def ci_counts(interval: Interval) -> dict[str, int]:
    """How many nodes have a CI wholly above 0, wholly below 0, or containing 0."""
    lo, hi = np.atleast_1d(interval.lo), np.atleast_1d(interval.hi)
    above, below = int(np.sum(lo > 0)), int(np.sum(hi < 0))
    return {"above": above, "below": below, "straddling": int(lo.size - above - below)}


def reduction_pct(baseline: np.ndarray, method: np.ndarray) -> np.ndarray:
    """Per-seed composite reduction of method against baseline in % (positive: method better);
    arrays of the same shape, paired element by element."""
    b, m = np.asarray(baseline, dtype=float), np.asarray(method, dtype=float)
    if b.shape != m.shape:
        raise ValueError(f"reduction_pct: baseline shape {b.shape} != method shape {m.shape}")
    return 100.0 * (b - m) / b
