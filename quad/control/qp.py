"""The MPC's QP solver behind one small interface: DAQP (dense, exact) or OSQP (ADMM).

Both solve the scaled condensed QP of :mod:`quad.control.mpc`:

    min_z 1/2 z' P z + q' z   s.t.  lower <= A z <= upper,   A = rows(n)

with n variables (three per stance force) and A (m, n) the constant constraint rows for that size,
given by the caller (the MPC's friction pyramid, five rows per force); "no bound" is +-NO_BOUND.
A solve takes the dense P (n, n), q (n,), the bounds (m,) and a warm start (x (n,), y (m,)); it
returns a :class:`QpResult` whose y follows OSQP's sign convention (> 0: upper bound active,
< 0: lower bound active, 0: inactive), which DAQP's multipliers share.
The MPC shifts (x, y) by one step for the next solve.

* :class:`DaqpSolver` (dual active set, exact to rounding): first the unconstrained optimum by
  Cholesky, kept when it meets every row (most of the MPC's QPs); else DAQP's public ``daqp.solve``
  on the rows that matter (growing until none else is violated), warm-started with the active set
  read off the signs of y. Deterministic: no time-based decisions.
* :class:`OsqpSolver` (today's solver, ``mpc.qp_solver: osqp``): one workspace per size, updated
  through OSQP's extension (``solver._solver``) when OSQP is the version that was checked
  (:data:`OSQP_DIRECT_VERSION`), through the public ``update``/``solve`` otherwise.

The only private calls (OSQP's extension) live in this module; ``direct=False`` forces the
public API (the tests check both give the same bits). DAQP is called through its public API only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Protocol

import daqp
import numpy as np
import osqp
import scipy.sparse as sp
from numba import njit

from quad.config import DaqpConfig, MpcConfig, OsqpConfig

Rows = Callable[[int], np.ndarray]   # n variables -> the dense constraint rows (m, n) of a QP of that size
OSQP_DIRECT_VERSION = "1.1.3"   # the version whose extension calls were checked against its public wrapper
OSQP_INFTY = osqp.constant("OSQP_INFTY")
NO_BOUND = OSQP_INFTY           # a bound at +-NO_BOUND is none (within DAQP's infinity too)
OSQP_OK = ("solved", "solved inaccurate")
DAQP_STATUS = {1: "solved", 2: "solved (soft)", -1: "primal infeasible", -2: "cycling", -3: "unbounded",
               -4: "iteration limit", -5: "nonconvex", -6: "overdetermined initial active set"}
DAQP_OK = (1, 2)                # optimal, soft optimal
DAQP_OVERDETERMINED = -6        # the initial (warm-start) active set is linearly dependent
_ACTIVE, _LOWER = 1, 2          # DAQP's constraint-state bits (sense)
COMPUTE_STEP = object()         # DaqpSolver.solve's default: compute the unconstrained step itself


@dataclasses.dataclass(frozen=True)
class QpResult:
    """One QP solve. x (n,) primal, y (m,) row multipliers (OSQP signs); both valid until the next
    solve of the same solver. ok: x is the solution to the solver's accuracy."""

    status: str
    ok: bool
    iterations: int
    x: np.ndarray
    y: np.ndarray


class QpSolver(Protocol):
    """Solves the MPC's scaled QP (module docstring); keeps whatever workspaces it needs."""

    def solve(self, P: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              x_warm: np.ndarray, y_warm: np.ndarray) -> QpResult: ...


def make_solver(cfg: MpcConfig, rows: Rows, *, direct: bool = True) -> QpSolver:
    """The solver named by ``cfg.qp_solver``, with its tolerances from params, for the rows ``rows``."""
    if cfg.qp_solver == "daqp":
        return DaqpSolver(cfg.daqp, rows)
    if cfg.qp_solver == "osqp":
        return OsqpSolver(cfg.osqp, rows, direct=direct)
    raise ValueError(f"mpc.qp_solver: expected daqp or osqp, got {cfg.qp_solver!r}")


class DaqpSolver:
    """DAQP through its public ``daqp.solve``, after an exact unconstrained step (module docstring).

    ``unconstrained_first``: z = -P^-1 q by Cholesky (:func:`unconstrained_step`); when it meets every
    row to ``primal_tol`` it is the optimum (all multipliers zero) and DAQP is not called. Otherwise
    DAQP solves the QP on the rows z violates and those of the warm-start active set; rows its solution
    violates are added and it solves again, at most ``cfg.row_rounds`` times (a relaxation whose optimum
    meets every row is the optimum), then on every row. DAQP is warm-started (``warm``) with the active
    set read off the signs of y_warm; an
    initial set it rejects as linearly dependent (exit -6) is retried cold, counted in ``cold_retries``.
    Bounds with lower > upper are reported infeasible without a solve (DAQP does not check them).
    (``daqp.Model``'s update recomputes the whole constraint factorisation, ~0.37 ms at n = 90, while
    one-shot ``daqp.solve`` forms it only once a row is active: bench/bench_qp.py.)
    """

    def __init__(self, cfg: DaqpConfig, rows: Rows, *, warm: bool = True, unconstrained_first: bool = True):
        self.cfg, self.rows, self.warm, self.unconstrained_first = cfg, rows, warm, unconstrained_first
        self.cold_retries = 0

    def solve(self, P, q, lower, upper, x_warm, y_warm, *, step=COMPUTE_STEP) -> QpResult:
        """step: the unconstrained step -P^-1 q if the caller has computed it (None: P is not positive
        definite), as quad.control.mpc's compiled plan does; by default it is computed here."""
        n, m, c = q.size, lower.size, self.cfg
        A = self.rows(n)        # C-contiguous float64, writable (daqp.solve's buffer type); DAQP only reads it
        if (lower > upper).any():   # DAQP does not check this itself
            return QpResult(status="primal infeasible", ok=False, iterations=0, x=np.full(n, np.nan),
                            y=np.zeros(m))
        z = step if step is not COMPUTE_STEP else unconstrained_step(P, q) if self.unconstrained_first else None
        work = None if z is None else _violated(A, z, lower, upper, c.primal_tol)
        if work is not None and not work.any():
            return QpResult(status="solved", ok=True, iterations=0, x=z, y=np.zeros(m))
        sense = np.zeros(m, dtype=np.int32)
        if self.warm:
            sense[y_warm > 0.0] = _ACTIVE
            sense[y_warm < 0.0] = _ACTIVE | _LOWER
        settings = dict(primal_tol=c.primal_tol, dual_tol=c.dual_tol, iter_limit=c.iter_limit)
        iterations = 0
        if work is not None:
            work |= sense != 0
            for _ in range(c.row_rounds):   # DAQP on the rows that matter so far, until none else is violated
                rows = np.flatnonzero(work)
                x, exitflag, info = self._daqp(P, q, A[rows], upper[rows], lower[rows], sense[rows], settings)
                iterations += int(info["iterations"])
                if exitflag not in DAQP_OK:
                    break
                more = _violated(A, x, lower, upper, c.primal_tol) & ~work
                if not more.any():
                    y = np.zeros(m)
                    y[rows] = info["lam"]
                    return QpResult(status=DAQP_STATUS[exitflag], ok=True, iterations=iterations, x=x, y=y)
                work |= more
        x, exitflag, info = self._daqp(P, q, A, upper, lower, sense, settings)
        return QpResult(status=DAQP_STATUS.get(exitflag, f"daqp exit {exitflag}"), ok=exitflag in DAQP_OK,
                        iterations=iterations + int(info["iterations"]), x=x, y=np.asarray(info["lam"]))

    def _daqp(self, P, q, A, upper, lower, sense, settings):
        """daqp.solve with the warm-start active set ``sense``, retried cold if DAQP rejects it."""
        x, _, exitflag, info = daqp.solve(P, q, A, upper, lower, sense, **settings)
        if exitflag == DAQP_OVERDETERMINED and np.any(sense):
            self.cold_retries += 1
            x, _, exitflag, info = daqp.solve(P, q, A, upper, lower, **settings)
        return np.asarray(x), exitflag, info


def unconstrained_step(P: np.ndarray, q: np.ndarray) -> np.ndarray | None:
    """argmin 1/2 z'Pz + q'z = -P^-1 q (n,) for P (n, n) symmetric positive definite; None if it is not."""
    try:
        return cholesky_solve(P, q)
    except np.linalg.LinAlgError:
        return None


@njit(cache=True)
def cholesky_solve(P, q):
    """-P^-1 q by P = L L' (LAPACK) and two triangular substitutions."""
    L = np.linalg.cholesky(P)
    n = q.size
    w = np.empty(n)
    for i in range(n):
        acc = -q[i]
        for k in range(i):
            acc -= L[i, k] * w[k]
        w[i] = acc / L[i, i]
    z = np.empty(n)
    for i in range(n - 1, -1, -1):
        acc = w[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * z[k]
        z[i] = acc / L[i, i]
    return z


@njit(cache=True)
def _violated(A, z, lower, upper, tol):
    """Rows (m,) bool where A z leaves [lower - tol, upper + tol], A (m, n) dense (NaN counts as violated)."""
    out = np.zeros(A.shape[0], dtype=np.bool_)
    for r in range(A.shape[0]):
        acc = 0.0
        for k in range(A.shape[1]):
            acc += A[r, k] * z[k]
        out[r] = not (acc <= upper[r] + tol and acc >= lower[r] - tol)
    return out


class OsqpSolver:
    """OSQP with one workspace per problem size, updated with the upper triangle of P and warm-started
    with (x, y). Its adaptive rho is tied to a fixed iteration interval, so solves are deterministic."""

    def __init__(self, cfg: OsqpConfig, rows: Rows, *, direct: bool = True):
        self.cfg, self.rows = cfg, rows
        self.direct = direct and osqp.__version__ == OSQP_DIRECT_VERSION
        self._solvers: dict[int, osqp.OSQP] = {}
        self._upper_index: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def solve(self, P, q, lower, upper, x_warm, y_warm) -> QpResult:
        n = q.size
        if n not in self._upper_index:   # (row, col) of the upper triangle in CSC order
            rows, cols = np.triu_indices(n)
            order = np.lexsort((rows, cols))   # by column, then by row
            self._upper_index[n] = (rows[order], cols[order])
        r, c = self._upper_index[n]
        p_upper = np.ascontiguousarray(P[r, c])
        lower = np.maximum(lower, -OSQP_INFTY)
        solver = self._solvers.get(n)
        if solver is None:
            solver = self._setup(n, p_upper, q, lower, upper)
        elif self.direct:
            solver._solver.update_data_vec(q=q, l=lower, u=upper)
            solver._solver.update_data_mat(P_x=p_upper, P_i=None, A_x=None, A_i=None)
        else:
            solver.update(Px=p_upper, q=q, l=lower, u=upper)
        solver.warm_start(x=x_warm, y=y_warm)
        if self.direct:
            ext = solver._solver
            ext.solve()
            status, iterations, x, y = ext.info.status, int(ext.info.iter), ext.solution.x, ext.solution.y
        else:
            res = solver.solve(raise_error=False)
            status, iterations, x, y = res.info.status, int(res.info.iter), res.x, res.y
        ok = status in OSQP_OK and bool(np.isfinite(x).all())
        return QpResult(status=status, ok=ok, iterations=iterations, x=x, y=y)

    def _setup(self, n, p_upper, q, lower, upper) -> osqp.OSQP:
        pattern = sp.triu(sp.csc_matrix(np.ones((n, n))), format="csc")
        pattern.data[:] = p_upper
        o = self.cfg
        solver = osqp.OSQP()
        solver.setup(P=pattern, q=q, A=sp.csc_matrix(self.rows(n)), l=lower, u=upper,
                     verbose=False, eps_abs=o.eps_abs, eps_rel=o.eps_rel, rho=o.rho, max_iter=o.max_iter,
                     polishing=False, warm_starting=True, adaptive_rho=True,
                     adaptive_rho_interval=o.adaptive_rho_interval, scaling=o.scaling,
                     check_termination=o.check_termination)
        self._solvers[n] = solver
        return solver
