"""Convex MPC for ground-reaction forces (eq. 9-13), condensed and solved by a dense QP solver.

    min_U  sum_{k=0}^{N-1} ||x(k+1) - x_ref(k+1)||_Q^2 + ||u(k)||_R^2
    s.t.   x(k+1) = A_d x(k) + B_d(k) u(k)
           |f_x|, |f_y| <= mu f_z,  f_z_min <= f_z <= f_z_max   on stance feet
           f = 0                                                on swing feet

Condensing writes the stacked states as X = A_qp x0 + B_qp U, so U is the only
decision variable. The structure of the SRBD (A_c^3 = 0, A_c^2 B_c = 0) gives every
block of B_qp in closed form; :func:`condense` uses it (compiled with numba) and
:func:`quad.reference.mpc.condense_reference` builds the same QP from explicit matrix powers. Swing-foot
forces are fixed to zero, so their columns are removed from B_qp: in a trot the QP has
half the variables (90 at N = 15).

The friction pyramid is in the world frame (flat ground), so the constraint
matrix depends only on the number of stance forces in the horizon. The QP
solver (:mod:`quad.control.qp`, ``mpc.qp_solver``: DAQP by default, OSQP as
the option) keeps one workspace per such count, updated (Hessian, gradient,
bounds) on every solve and warm-started from the previous solution shifted by
one step (primal and multipliers; DAQP reads its active set off the latter).
Both solvers are deterministic: the same inputs give bit-identical forces.

A time-varying B_d(k) carries the moment arms of each step (planned foot
positions minus the reference COM); A_d uses the reference yaw.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from quad.config import MpcConfig, RobotConfig
from quad.control.mpc_kernels import (
    PLAN_ACCEPTED,
    PLAN_NO_STANCE,
    PLAN_NOT_DEFINITE,
    PLAN_SOLVE,
    accept,
    condense_kernel,
    scaled_qp,
    shifted,
    stance_columns,
    unconstrained_plan,
    warm_start,
)
from quad.control.pyramid import dense_friction_matrix, project_force
from quad.control.qp import COMPUTE_STEP, OSQP_OK, DaqpSolver, QpSolver, make_solver

OK_STATUSES = OSQP_OK   # OSQP's accepted statuses (the WBIC's OSQP reference reads them here)


@dataclasses.dataclass(frozen=True)
class MpcSolution:
    """One MPC solve. forces_W (N, 4, 3): planned ground forces on the robot, world frame."""

    forces_W: np.ndarray
    status: str
    ok: bool
    iterations: int
    solve_s: float


@dataclasses.dataclass(frozen=True)
class CondensedQp:
    """The QP min 1/2 U'PU + q'U over the stance forces only.

    P (n, n) dense symmetric, q (n,), columns (n,) int: index of each variable
    in the full (N * 12,) force vector.
    """

    P: np.ndarray
    q: np.ndarray
    columns: np.ndarray


def condense(*, x0: np.ndarray, x_ref: np.ndarray, r_W: np.ndarray, contacts: np.ndarray, yaw: float,
             q_diag: np.ndarray, r_weight: float, mass_kg: float, inertia_B: np.ndarray | None = None, dt: float,
             inv_inertia_B: np.ndarray | None = None) -> CondensedQp:
    """Condensed QP of eq. 9-10 (compiled fast path; quad.reference.mpc.condense_reference is the plain one).

    x0 (13,); x_ref (N, 12): references of x(1)..x(N); r_W (N, 4, 3); contacts (N, 4) bool;
    q_diag (12,) the Q diagonal in eq. 6 order; inertia_B (3, 3) diagonal, or its inverse
    inv_inertia_B (:func:`inverse_inertia`, what ConvexMpc keeps) instead.
    """
    if inv_inertia_B is None:
        if inertia_B is None:
            raise TypeError("condense: give inertia_B or inv_inertia_B")
        inv_inertia_B = inverse_inertia(inertia_B)
    x0, x_ref, r_W, q_diag = (np.ascontiguousarray(a, dtype=float) for a in (x0, x_ref, r_W, q_diag))
    columns = stance_columns(np.ascontiguousarray(contacts, dtype=np.bool_))
    hessian, gradient = condense_kernel(x0, x_ref, r_W, columns, float(yaw), q_diag, float(r_weight), float(mass_kg),
                                        inv_inertia_B, float(dt))
    return CondensedQp(P=hessian, q=gradient, columns=columns)


def inverse_inertia(inertia_B: np.ndarray) -> np.ndarray:
    """The inverse (3, 3) of a diagonal inertia (3, 3), as the condensing kernel takes it."""
    return np.diag(1.0 / np.diag(inertia_B))


class ConvexMpc:
    """Stateful solver wrapper: the QP solver's workspaces and the warm start live here, named.

    Before the solver sees it, the QP is scaled per force: u = d z with one d per stance force
    (1 / sqrt of the mean Hessian diagonal of its three components). Because every friction
    row involves one force only, the pyramid rows are unchanged in z and only the f_z bounds
    (divided by d) vary, so no solver-side scaling is needed.
    """

    def __init__(self, robot: RobotConfig, cfg: MpcConfig, *, direct: bool = True, fused: bool = True):
        """direct: OSQP through its extension (quad.control.qp). fused: with DAQP, build the QP and try
        its unconstrained step in one compiled call (:func:`unconstrained_plan`); False: the same steps
        one call each (the reference the tests hold it to, bit for bit)."""
        self.cfg = cfg
        self.mass_kg = robot.mass_kg
        self.r_weight = cfg.r_weight
        self._model_mass_kg = robot.mass_kg
        self.inertia_B = np.diag(robot.inertia_B_kgm2)
        self._inv_inertia_B = inverse_inertia(self.inertia_B)
        self.qp: QpSolver = make_solver(cfg, self._rows, direct=direct)
        self.fused = fused and isinstance(self.qp, DaqpSolver) and self.qp.unconstrained_first
        self._workspaces: dict[int, tuple[np.ndarray, ...]] = {}
        self.last_forces_W = np.zeros((cfg.horizon_steps, 4, 3))
        self.last_duals = np.zeros((cfg.horizon_steps, 4, 5))  # per force row, unscaled (force units)
        self.failures = 0

    def set_mass(self, mass_kg: float, *, scale_inertia: bool) -> None:
        """Use an SRBD mass other than the model's from the next solve (mpc.adapt_mass), with R scaled by
        (model mass / mass)^2: the same force-per-acceleration trade-off (the cost's R f^2 with f = m a
        is R m^2 a^2). scale_inertia (mpc.adapt_inertia): the inertia scaled by mass / model mass too,
        as if the load were spread like the robot's own mass (its true shape is not estimated)."""
        self.mass_kg = float(mass_kg)
        ratio = self._model_mass_kg / self.mass_kg
        self.r_weight = self.cfg.r_weight * ratio ** 2
        self._inv_inertia_B = inverse_inertia(self.inertia_B) * (ratio if scale_inertia else 1.0)

    def _workspace(self, n_steps: int) -> tuple[np.ndarray, ...]:
        """The fused plan's output arrays for a horizon of n_steps (made once per horizon): P (n, n),
        q, d, lower, upper (5 n / 3), columns (int), step, for n = 12 n_steps variables at most."""
        ws = self._workspaces.get(n_steps)
        if ws is None:
            n = 12 * n_steps
            ws = self._workspaces[n_steps] = (np.empty((n, n)), np.empty(n), np.empty(n), np.empty(5 * n // 3),
                                              np.empty(5 * n // 3), np.empty(n, dtype=np.int64), np.empty(n))
        return ws

    def _rows(self, n: int) -> np.ndarray:
        """Dense constraint rows (5 n / 3, n) of a QP with n variables: the friction pyramid's
        (quad.control.pyramid.dense_friction_matrix: one array per (n, mu), shared by every MPC of the process)."""
        return dense_friction_matrix(n // 3, self.cfg.friction_coefficient)

    def solve(self, *, x0: np.ndarray, x_ref: np.ndarray, r_W: np.ndarray, contacts: np.ndarray, yaw: float,
              q_diag: np.ndarray) -> MpcSolution:
        """Solve once. Shapes as in :func:`condense`. On failure the previous plan, shifted, is kept.

        ``solve_s`` in the result is the wall time of build + solve.
        """
        start = time.perf_counter()
        cfg = self.cfg
        contacts = np.ascontiguousarray(contacts, dtype=np.bool_)
        if self.last_forces_W.shape[0] != contacts.shape[0]:  # a horizon other than the configured one
            self.last_forces_W = np.zeros((contacts.shape[0], 4, 3))
            self.last_duals = np.zeros((contacts.shape[0], 4, 5))
        forces = np.zeros(self.last_forces_W.size)
        ok, iterations, step = True, 0, COMPUTE_STEP
        if self.fused:
            ws = self._workspace(contacts.shape[0])
            plan, n, n_z = unconstrained_plan(
                np.ascontiguousarray(x0, dtype=float), np.ascontiguousarray(x_ref, dtype=float),
                np.ascontiguousarray(r_W, dtype=float), contacts, float(yaw), np.ascontiguousarray(q_diag, dtype=float),
                float(self.r_weight), float(self.mass_kg), self._inv_inertia_B, float(cfg.step_s),
                float(cfg.force_z_min_N), float(cfg.force_z_max_N), float(cfg.friction_coefficient),
                float(cfg.daqp.primal_tol), forces, *ws)
            if plan in (PLAN_SOLVE, PLAN_NOT_DEFINITE):   # the QP for the solver, from the workspace
                m = 5 * (n // 3)
                p_scaled, q_scaled, d = np.ascontiguousarray(ws[0][:n, :n]), ws[1][:n], ws[2][:n]
                lower, upper, columns = ws[3][:m], ws[4][:m], ws[5][:n]
                step = None if plan == PLAN_NOT_DEFINITE else ws[6][:n_z]
        else:
            qp = condense(x0=x0, x_ref=x_ref, r_W=r_W, contacts=contacts, yaw=yaw, q_diag=q_diag,
                          r_weight=self.r_weight, mass_kg=self.mass_kg, inv_inertia_B=self._inv_inertia_B,
                          dt=cfg.step_s)
            columns = qp.columns
            plan = PLAN_NO_STANCE if qp.q.size == 0 else PLAN_SOLVE
            if plan == PLAN_SOLVE:
                d, p_scaled, q_scaled, lower, upper = scaled_qp(qp.P, qp.q, cfg.force_z_min_N, cfg.force_z_max_N)
        if plan == PLAN_NO_STANCE:  # every foot in the air over the whole horizon
            status = "no stance"
        elif plan == PLAN_ACCEPTED:  # the unconstrained step meets every row: the optimum, multipliers 0
            status = "solved"
            self.last_duals = np.zeros((contacts.shape[0], 4, 5))
        else:
            # Warm start: the previous plan (primal and dual) shifted by one step, last step repeated.
            x_warm, y_warm = warm_start(self.last_forces_W, self.last_duals, contacts, columns, d)
            res = self.qp.solve(p_scaled, q_scaled, lower, upper, x_warm, y_warm, **(
                {} if step is COMPUTE_STEP else {"step": step}))
            status, iterations, ok = res.status, res.iterations, res.ok and bool(np.isfinite(res.x).all())
            if ok:
                self.last_duals = accept(res.x, res.y, d, columns, contacts, cfg.friction_coefficient,
                                         cfg.force_z_min_N, cfg.force_z_max_N, forces)
            else:
                forces = shifted(self.last_forces_W, contacts).ravel()
                self.failures += 1
        forces = forces.reshape(self.last_forces_W.shape)
        self.last_forces_W = forces
        return MpcSolution(forces_W=forces.copy(), status=status, ok=ok, iterations=iterations,
                           solve_s=time.perf_counter() - start)


def project_to_cone(forces: np.ndarray, mu: float, fz_min: float, fz_max: float,
                    contacts: np.ndarray) -> np.ndarray:
    """Clip a (N * 12,) force plan into the bounds and the pyramid exactly.

    OSQP meets constraints to its tolerance (about eps_abs in scaled units); clipping f_z,
    then f_x, f_y to +-mu f_z, removes that residual so the forces sent to the robot satisfy
    the friction cone to rounding (quad.control.pyramid.project_force). Swing feet stay exactly zero.
    """
    f = np.array(forces, dtype=float).ravel()
    on = np.asarray(contacts, dtype=bool).ravel()
    for i in range(on.size):
        project_force(f, 3 * i, on[i], mu, fz_min, fz_max)
    return f


