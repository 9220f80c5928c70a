"""Convex MPC for ground-reaction forces (eq. 9-13), condensed and solved by OSQP.

    min_U  sum_{k=0}^{N-1} ||x(k+1) - x_ref(k+1)||_Q^2 + ||u(k)||_R^2
    s.t.   x(k+1) = A_d x(k) + B_d(k) u(k)
           |f_x|, |f_y| <= mu f_z,  f_z_min <= f_z <= f_z_max   on stance feet
           f = 0                                                on swing feet

Condensing writes the stacked states as X = A_qp x0 + B_qp U, so U is the only
decision variable. Swing-foot forces are fixed to zero, so their columns are
removed from B_qp: in a trot the QP has half the variables (90 at N = 15).

The friction pyramid is in the world frame (flat ground), so the constraint
matrix depends only on the number of stance forces in the horizon. One OSQP
workspace is kept per such count and updated (Hessian values, gradient) on
every solve, warm-started from the previous solution shifted by one step.
OSQP's adaptive rho is set to a fixed iteration interval, not a fraction of
the setup time, so that the same inputs give bit-identical forces.

A time-varying B_d(k) carries the moment arms of each step (planned foot
positions minus the reference COM); A_d uses the reference yaw.
"""

from __future__ import annotations

import dataclasses
import functools
import time

import numpy as np
import osqp
import scipy.sparse as sp

from quad.config import MpcConfig, RobotConfig
from quad.control import srbd

OK_STATUSES = ("solved", "solved inaccurate")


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
    """The QP in OSQP's form min 1/2 U'PU + q'U over the stance forces only.

    P (n, n) dense symmetric, q (n,), columns (n,) int: index of each variable
    in the full (N * 12,) force vector.
    """

    P: np.ndarray
    q: np.ndarray
    columns: np.ndarray


def condense(*, x0: np.ndarray, x_ref: np.ndarray, r_W: np.ndarray, contacts: np.ndarray, yaw: float,
             q_diag: np.ndarray, r_weight: float, mass_kg: float, inertia_B: np.ndarray, dt: float) -> CondensedQp:
    """Condensed QP of eq. 9-10 (fast path; :func:`condense_reference` is the plain one).

    x0 (13,); x_ref (N, 12): references of x(1)..x(N); r_W (N, 4, 3); contacts (N, 4) bool;
    q_diag (12,) the Q diagonal in eq. 6 order.

    Block (k, j) of B_qp is A_d^(k-j) B_d(j) = B_d(j) + (k-j) dt A_c B_d(j) for k >= j, exactly,
    since A_c^2 B_d = 0. With b = B_d's column of a variable and a = A_c B_d's, and the same Q at
    every step, the Hessian is a sum of four (n, n) Gram matrices weighted by closed-form sums
    over the horizon (S0, S1, S2 of :func:`_lag_sums`); no (12N, n) matrix is formed.
    """
    n_steps = x_ref.shape[0]
    a_c = srbd.continuous_a(yaw)
    b_c = srbd.continuous_b(r_W, yaw, mass_kg, inertia_B)                # (N, 13, 12)
    _, b_d = srbd.discretise(a_c, b_c, dt)
    x_free = srbd.free_response(a_c, dt, x0, n_steps)                    # (N, 13)
    columns = np.flatnonzero(np.repeat(np.asarray(contacts, dtype=bool).ravel(), 3))
    step_of_col, input_of_col = np.divmod(columns, 12)
    b = b_d[step_of_col, :12, input_of_col]                              # (n, 12)
    a = (a_c[:12] @ b_d)[step_of_col, :, input_of_col]                   # (n, 12)
    q = np.asarray(q_diag, dtype=float)
    bq, aq = b * q, a * q
    s0, s1, s2 = _lag_sums(step_of_col.tobytes(), n_steps, dt)
    cross = s1 * (bq @ a.T)
    hessian = s0 * (bq @ b.T) + cross + cross.T + s2 * (aq @ a.T)
    hessian.flat[:: columns.size + 1] += r_weight
    # Gradient B_s' Q (X_free - X_ref), with the same split: E_M (n, 12) and E_T (n, 12).
    error = x_free[:, :12] - np.asarray(x_ref, dtype=float)              # (N, 12)
    lag = np.arange(n_steps)[:, None] - step_of_col[None, :]             # (N, n)
    after = lag >= 0
    e_m = after.T.astype(float) @ error
    e_t = (np.where(after, lag, 0) * dt).T @ error
    gradient = (bq * e_m).sum(axis=1) + (aq * e_t).sum(axis=1)
    return CondensedQp(P=hessian, q=gradient, columns=columns)


@functools.lru_cache(maxsize=256)
def _lag_sums(step_of_col_bytes: bytes, n_steps: int, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sums over k = max(j_c, j_d) .. N-1 of 1, (k - j_d) dt and (k - j_c)(k - j_d) dt^2: each (n, n).

    Depends only on which step each variable belongs to, so it is cached by that pattern
    (a periodic gait has a handful). The arrays are read-only.
    """
    step_of_col = np.frombuffer(step_of_col_bytes, dtype=np.int64)
    j_c = step_of_col[:, None].astype(float)
    j_d = step_of_col[None, :].astype(float)
    first = np.maximum(j_c, j_d)
    count = n_steps - first
    tri = count * (count - 1) / 2.0
    lag_c, lag_d = first - j_c, first - j_d
    s0 = count
    s1 = (count * lag_d + tri) * dt
    s2 = (count * lag_c * lag_d + (lag_c + lag_d) * tri + (count - 1) * count * (2 * count - 1) / 6.0) * dt * dt
    for s in (s0, s1, s2):
        s.flags.writeable = False
    return s0, s1, s2


def condense_reference(*, x0: np.ndarray, x_ref: np.ndarray, r_W: np.ndarray, contacts: np.ndarray, yaw: float,
                       q_diag: np.ndarray, r_weight: float, mass_kg: float, inertia_B: np.ndarray,
                       dt: float) -> CondensedQp:
    """The same QP built the plain way: B_qp from explicit matrix powers, then B' Q B."""
    n_steps = x_ref.shape[0]
    a_c = srbd.continuous_a(yaw)
    a_d, b_d = srbd.discretise(a_c, srbd.continuous_b(r_W, yaw, mass_kg, inertia_B), dt)
    n_x, n_u = srbd.N_STATE, srbd.N_INPUT
    a_qp = np.zeros((n_steps * n_x, n_x))
    b_qp = np.zeros((n_steps * n_x, n_steps * n_u))
    for k in range(n_steps):
        a_qp[k * n_x:(k + 1) * n_x] = np.linalg.matrix_power(a_d, k + 1)
        for j in range(k + 1):
            b_qp[k * n_x:(k + 1) * n_x, j * n_u:(j + 1) * n_u] = np.linalg.matrix_power(a_d, k - j) @ b_d[j]
    q_full = np.diag(np.tile(np.append(np.asarray(q_diag, dtype=float), 0.0), n_steps))
    x_ref_full = np.hstack([np.asarray(x_ref, dtype=float), np.zeros((n_steps, 1))]).ravel()
    columns = np.flatnonzero(np.repeat(np.asarray(contacts, dtype=bool).ravel(), 3))
    b_s = b_qp[:, columns]
    hessian = b_s.T @ q_full @ b_s + r_weight * np.eye(columns.size)
    gradient = b_s.T @ q_full @ (a_qp @ x0 - x_ref_full)
    return CondensedQp(P=hessian, q=gradient, columns=columns)


class ConvexMpc:
    """Stateful solver wrapper: OSQP workspaces and the warm start live here, named.

    Before OSQP sees it, the QP is scaled per force: u = d z with one d per stance force
    (1 / sqrt of the mean Hessian diagonal of its three components). Because every friction
    row involves one force only, the pyramid rows are unchanged in z and only the f_z bounds
    (divided by d) vary, so OSQP's own (costly, per-update) Ruiz scaling can stay off.
    """

    def __init__(self, robot: RobotConfig, cfg: MpcConfig):
        self.cfg = cfg
        self.mass_kg = robot.mass_kg
        self.inertia_B = np.diag(robot.inertia_B_kgm2)
        self._solvers: dict[int, tuple[osqp.OSQP, tuple[np.ndarray, np.ndarray]]] = {}
        self.last_forces_W = np.zeros((cfg.horizon_steps, 4, 3))
        self.failures = 0

    def _solver(self, P: np.ndarray, q: np.ndarray, d_force: np.ndarray) -> osqp.OSQP:
        n = q.size
        cfg = self.cfg
        lower, upper = _bounds(n // 3, cfg.force_z_min_N, cfg.force_z_max_N, d_force)
        if n not in self._solvers:
            lower_idx = np.tril_indices(n)  # row-major lower triangle == CSC order of the upper triangle
            a = friction_matrix(n // 3, cfg.friction_coefficient)
            p_upper = sp.triu(sp.csc_matrix(np.ones((n, n))), format="csc")
            p_upper.data[:] = P[lower_idx]
            o = cfg.osqp
            solver = osqp.OSQP()
            solver.setup(P=p_upper, q=q, A=a, l=lower, u=upper, verbose=False, eps_abs=o.eps_abs,
                         eps_rel=o.eps_rel, max_iter=o.max_iter, polishing=False, warm_starting=True,
                         adaptive_rho=True, adaptive_rho_interval=o.adaptive_rho_interval, scaling=o.scaling,
                         check_termination=o.check_termination)
            self._solvers[n] = (solver, lower_idx)
            return solver
        solver, lower_idx = self._solvers[n]
        solver.update(Px=P[lower_idx], q=q, l=lower, u=upper)
        return solver

    def solve(self, *, x0: np.ndarray, x_ref: np.ndarray, r_W: np.ndarray, contacts: np.ndarray, yaw: float,
              q_diag: np.ndarray) -> MpcSolution:
        """Solve once. Shapes as in :func:`condense`. On failure the previous plan, shifted, is kept.

        ``solve_s`` in the result is the wall time of build + solve.
        """
        start = time.perf_counter()
        contacts = np.asarray(contacts, dtype=bool)
        qp = condense(x0=x0, x_ref=x_ref, r_W=r_W, contacts=contacts, yaw=yaw, q_diag=q_diag,
                      r_weight=self.cfg.r_weight, mass_kg=self.mass_kg, inertia_B=self.inertia_B,
                      dt=self.cfg.step_s)
        if self.last_forces_W.shape[0] != contacts.shape[0]:  # a horizon other than the configured one
            self.last_forces_W = np.zeros((contacts.shape[0], 4, 3))
        shifted = np.concatenate([self.last_forces_W[1:], self.last_forces_W[-1:]], axis=0)
        forces = np.zeros(shifted.size)
        if qp.q.size == 0:  # every foot in the air over the whole horizon
            status, iterations = "no stance", 0
        else:
            d_force = 1.0 / np.sqrt(qp.P.diagonal().reshape(-1, 3).mean(axis=1))
            d = np.repeat(d_force, 3)
            solver = self._solver(qp.P * d[:, None] * d[None, :], qp.q * d, d_force)
            solver.warm_start(x=shifted.reshape(-1)[qp.columns] / d)
            result = solver.solve(raise_error=False)
            status, iterations = result.info.status, int(result.info.iter)
            if status in OK_STATUSES and np.all(np.isfinite(result.x)):
                forces[qp.columns] = result.x * d
                forces = project_to_cone(forces, self.cfg.friction_coefficient, self.cfg.force_z_min_N,
                                         self.cfg.force_z_max_N, contacts)
            else:
                forces = (shifted * contacts[:, :, None]).ravel()
                self.failures += 1
        forces = forces.reshape(shifted.shape)
        self.last_forces_W = forces
        return MpcSolution(forces_W=forces.copy(), status=status, ok=status in OK_STATUSES or status == "no stance",
                           iterations=iterations, solve_s=time.perf_counter() - start)


def project_to_cone(forces: np.ndarray, mu: float, fz_min: float, fz_max: float,
                    contacts: np.ndarray) -> np.ndarray:
    """Clip a (N * 12,) force plan into the bounds and the pyramid exactly.

    OSQP meets constraints to its tolerance (about eps_abs in scaled units); clipping f_z,
    then f_x, f_y to +-mu f_z, removes that residual so the forces sent to the robot satisfy
    the friction cone to rounding. Swing feet stay exactly zero.
    """
    f = forces.reshape(-1, 3).copy()
    on = np.asarray(contacts, dtype=bool).ravel()
    fz = np.clip(f[:, 2], fz_min, fz_max) * on
    limit = mu * fz
    f[:, 0] = np.clip(f[:, 0], -limit, limit)
    f[:, 1] = np.clip(f[:, 1], -limit, limit)
    f[:, 2] = fz
    return f.ravel()


def friction_matrix(n_forces: int, mu: float) -> sp.csc_matrix:
    """Rows (5n, 3n) per force: +-f_x - mu f_z <= 0, +-f_y - mu f_z <= 0, and f_z (bounded)."""
    block = np.array([[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu], [0.0, -1.0, -mu], [0.0, 0.0, 1.0]])
    return sp.kron(sp.eye(n_forces), sp.csc_matrix(block), format="csc")


def _bounds(n_forces: int, fz_min: float, fz_max: float, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds (5n,) of :func:`friction_matrix` rows for forces f = scale * z."""
    lower = np.full((n_forces, 5), -np.inf)
    upper = np.zeros((n_forces, 5))
    lower[:, 4] = fz_min / scale
    upper[:, 4] = fz_max / scale
    return lower.ravel(), upper.ravel()
