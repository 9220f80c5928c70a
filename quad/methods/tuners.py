"""Ask/tell black-box tuners of Q at one command (the baselines stage's methods), on natural log Q.

A tuner proposes points with :meth:`ask` (an array (k, 12) of ln Q, k >= 1, inside the bounds),
is told their composites with :meth:`tell` (same points, values (k,)), and stops when its budget
of evaluations is used (:attr:`remaining` == 0). It is deterministic given its seed and the values
it is told, so a run can be replayed from logged values (the stage's resume).

- ``random``: Q_ii ~ U[lo, hi] (the collection's distribution), ``batch`` points per ask;
- ``cmaes``: CMA-ES (the ``cmaes`` package) on ln Q within [ln lo, ln hi], started at the centre of
  the box with step ``sigma`` and ``population`` candidates per generation (the last generation is
  cut to the budget and not told, as CMA-ES needs whole generations);
- ``bo``: Bayesian optimisation with Optuna's GPSampler (a Gaussian process with a Matérn kernel and
  log expected improvement), ``startup`` random trials first, one point per ask (its ask is
  sequential: a GP fit per trial).

The best point is the lowest value told (:meth:`best`): an optimistic figure (a minimum over noisy
tries) that the validate stage never reports; it re-evaluates the point on fresh seeds.
"""

from __future__ import annotations

import math

import numpy as np

from quad.config.fields import Q_MAX

DIM = 12


class Tuner:
    """Common bookkeeping: budget, bounds, the best point told so far."""

    def __init__(self, *, budget: int, q_range: tuple[float, float]):
        if budget < 1:
            raise ValueError(f"budget: {budget} (must be >= 1)")
        if not 0.0 < q_range[0] < q_range[1] <= Q_MAX:
            raise ValueError(f"q_range: {tuple(q_range)!r} (must satisfy 0 < lo < hi <= {Q_MAX:g}, the Q bound)")
        self.lo, self.hi = math.log(q_range[0]), math.log(q_range[1])
        self.remaining = budget
        self.best_value = math.inf
        self.best_log_q: np.ndarray | None = None

    def ask(self) -> np.ndarray:
        raise NotImplementedError

    def tell(self, log_q: np.ndarray, values: np.ndarray) -> None:
        log_q, values = np.atleast_2d(log_q), np.asarray(values, dtype=float)
        self.remaining -= len(values)
        i = int(np.argmin(values))
        if values[i] < self.best_value:
            self.best_value, self.best_log_q = float(values[i]), log_q[i].copy()

    def best(self) -> tuple[np.ndarray, float]:
        """(ln Q (12,), value) of the best point told."""
        return self.best_log_q, self.best_value


class RandomTuner(Tuner):
    def __init__(self, *, budget: int, q_range: tuple[float, float], seed: int, batch: int):
        super().__init__(budget=budget, q_range=q_range)
        self.rng, self.batch, self.q_range = np.random.default_rng(seed), batch, q_range

    def ask(self) -> np.ndarray:
        k = min(self.batch, self.remaining)
        return np.log(self.rng.uniform(self.q_range[0], self.q_range[1], size=(k, DIM)))


class CmaesTuner(Tuner):
    def __init__(self, *, budget: int, q_range: tuple[float, float], seed: int, population: int, sigma: float):
        super().__init__(budget=budget, q_range=q_range)
        import cmaes

        bounds = np.tile([self.lo, self.hi], (DIM, 1))
        self.cma = cmaes.CMA(mean=np.full(DIM, (self.lo + self.hi) / 2), sigma=sigma, bounds=bounds, seed=seed,
                             population_size=population)

    def ask(self) -> np.ndarray:
        k = min(self.cma.population_size, self.remaining)
        return np.array([self.cma.ask() for _ in range(k)])

    def tell(self, log_q: np.ndarray, values: np.ndarray) -> None:
        super().tell(log_q, values)
        if len(values) == self.cma.population_size:
            self.cma.tell(list(zip(np.atleast_2d(log_q), np.asarray(values, dtype=float).tolist(), strict=True)))


class BoTuner(Tuner):
    def __init__(self, *, budget: int, q_range: tuple[float, float], seed: int, startup: int):
        super().__init__(budget=budget, q_range=q_range)
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        sampler = optuna.samplers.GPSampler(seed=seed, n_startup_trials=startup,
                                            independent_sampler=optuna.samplers.RandomSampler(seed=seed))
        self.study = optuna.create_study(sampler=sampler, direction="minimize")
        self.space = {f"lq{i}": optuna.distributions.FloatDistribution(self.lo, self.hi) for i in range(DIM)}
        self.trial = None

    def ask(self) -> np.ndarray:
        self.trial = self.study.ask(self.space)
        return np.array([[self.trial.params[f"lq{i}"] for i in range(DIM)]])

    def tell(self, log_q: np.ndarray, values: np.ndarray) -> None:
        super().tell(log_q, values)
        self.study.tell(self.trial, float(np.asarray(values).ravel()[0]))
        self.trial = None


def make_tuner(name: str, *, budget: int, q_range: tuple[float, float], seed: int, batch: int = 8,
               population: int = 11, sigma: float = 1.15, startup: int = 20) -> Tuner:
    """A tuner by name (random | cmaes | bo)."""
    if name == "random":
        return RandomTuner(budget=budget, q_range=q_range, seed=seed, batch=batch)
    if name == "cmaes":
        return CmaesTuner(budget=budget, q_range=q_range, seed=seed, population=population, sigma=sigma)
    if name == "bo":
        return BoTuner(budget=budget, q_range=q_range, seed=seed, startup=startup)
    raise ValueError(f"tuner: {name!r} is not one of random, cmaes, bo")


def minimise(tuner: Tuner, objective) -> list[float]:
    """Run a tuner to its budget on objective(ln Q (k, 12)) -> (k,); the best-so-far after each evaluation."""
    curve: list[float] = []
    while tuner.remaining > 0:
        x = tuner.ask()
        y = np.asarray(objective(x), dtype=float)
        tuner.tell(x, y)
        for v in y:
            curve.append(min(v, curve[-1]) if curve else float(v))
    return curve
