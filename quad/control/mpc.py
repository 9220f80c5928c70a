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
from numba import njit

from quad.config import MpcConfig, RobotConfig
from quad.control.pyramid import dense_friction_matrix, project_force
from quad.control.qp import NO_BOUND, OSQP_OK, QpSolver, make_solver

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
    columns = _stance_columns(np.ascontiguousarray(contacts, dtype=np.bool_))
    hessian, gradient = _condense_kernel(x0, x_ref, r_W, columns, float(yaw), q_diag, float(r_weight), float(mass_kg),
                                         inv_inertia_B, float(dt))
    return CondensedQp(P=hessian, q=gradient, columns=columns)


def inverse_inertia(inertia_B: np.ndarray) -> np.ndarray:
    """The inverse (3, 3) of a diagonal inertia (3, 3), as the condensing kernel takes it."""
    return np.diag(1.0 / np.diag(inertia_B))


@njit(cache=True)
def _stance_columns(contacts):
    """Indices (n,) of the stance feet's force components in the (N * 12,) force vector."""
    n_steps = contacts.shape[0]
    columns = np.empty(3 * int(contacts.sum()), dtype=np.int64)
    v = 0
    for k in range(n_steps):
        for leg in range(4):
            if contacts[k, leg]:
                for a in range(3):
                    columns[v] = 12 * k + 3 * leg + a
                    v += 1
    return columns


@njit(cache=True)
def _condense_kernel(x0, x_ref, r_W, columns, yaw, q, r_weight, mass, inv_inertia_B, dt):
    """Hessian (n, n) and gradient (n,) of the condensed QP over the stance forces ``columns``.

    For variable c (step j, leg l, axis i), with m = I_W^-1 (r_jl x e_i), alpha_c = [R_z^T m; e_i/mass]
    and beta_c = [m; e_i/mass] (6,): B_d e_c = b_c = [alpha_c dt^2/2; beta_c dt] and A_c B_d e_c =
    a_c = [alpha_c dt; 0]. Block (k, j) of B_qp is b + (k - j) dt a for k >= j (exact, A_c^2 B_d = 0),
    so with Q = diag(q_a, q_b) (6 + 6):
    P_cd = sum over k >= max(j_c, j_d) of (b_c + (k - j_c) dt a_c)' Q (b_d + (k - j_d) dt a_d) + r [c = d]
         = cA(j_c, j_d) <alpha_c, alpha_d>_qa + cB(j_c, j_d) <beta_c, beta_d>_qb + r [c = d],
    cA = S0 dt^4/4 + (S1 + S1') dt^3/2 + S2 dt^2 and cB = S0 dt^2, where S0, S1, S2 are the sums of 1,
    (k - j_d) dt and (k - j_c)(k - j_d) dt^2 over k = max(j_c, j_d) .. N-1. The e_i/mass halves of
    alpha and beta are one-hot, so each product is a 3-vector dot plus one term for equal axes.
    """
    n_steps = x_ref.shape[0]
    n = columns.size
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    inv_i_w = rz @ inv_inertia_B @ rz.T
    alpha = np.empty((n, 3))   # R_z^T m, the rotational half of alpha (its other half is e_i / mass)
    beta = np.empty((n, 3))    # m
    step = np.empty(n, dtype=np.int64)
    axis_of = np.empty(n, dtype=np.int64)
    for v in range(n):
        col = columns[v]
        j, rem = col // 12, col % 12
        leg, axis = rem // 3, rem % 3
        step[v], axis_of[v] = j, axis
        rx, ry, rz_ = r_W[j, leg, 0], r_W[j, leg, 1], r_W[j, leg, 2]
        if axis == 0:    # r x e_x
            c0, c1, c2 = 0.0, rz_, -ry
        elif axis == 1:  # r x e_y
            c0, c1, c2 = -rz_, 0.0, rx
        else:            # r x e_z
            c0, c1, c2 = ry, -rx, 0.0
        for i in range(3):
            beta[v, i] = inv_i_w[i, 0] * c0 + inv_i_w[i, 1] * c1 + inv_i_w[i, 2] * c2
        for i in range(3):
            alpha[v, i] = rz[0, i] * beta[v, 0] + rz[1, i] * beta[v, 1] + rz[2, i] * beta[v, 2]
    # Horizon coefficients per pair of steps (N, N).
    c_a = np.empty((n_steps, n_steps))
    c_b = np.empty((n_steps, n_steps))
    for ju in range(n_steps):
        for jw in range(n_steps):
            first = max(ju, jw)
            cnt = n_steps - first
            tri = cnt * (cnt - 1) / 2.0
            lu, lw = first - ju, first - jw
            s1_sum = (cnt * (lu + lw) + 2.0 * tri) * dt
            s2 = (cnt * lu * lw + (lu + lw) * tri + (cnt - 1) * cnt * (2 * cnt - 1) / 6.0) * dt * dt
            c_a[ju, jw] = cnt * dt ** 4 / 4.0 + s1_sum * dt ** 3 / 2.0 + s2 * dt * dt
            c_b[ju, jw] = cnt * dt * dt
    inv_mass2 = 1.0 / (mass * mass)
    hessian = np.empty((n, n))
    for u in range(n):
        ju, au = step[u], axis_of[u]
        wa0, wa1, wa2 = q[0] * alpha[u, 0], q[1] * alpha[u, 1], q[2] * alpha[u, 2]
        wb0, wb1, wb2 = q[6] * beta[u, 0], q[7] * beta[u, 1], q[8] * beta[u, 2]
        for w in range(u, n):
            dot_a = wa0 * alpha[w, 0] + wa1 * alpha[w, 1] + wa2 * alpha[w, 2]
            dot_b = wb0 * beta[w, 0] + wb1 * beta[w, 1] + wb2 * beta[w, 2]
            if axis_of[w] == au:
                dot_a += q[3 + au] * inv_mass2
                dot_b += q[9 + au] * inv_mass2
            jw = step[w]
            h = c_a[ju, jw] * dot_a + c_b[ju, jw] * dot_b
            hessian[u, w] = h
            hessian[w, u] = h
        hessian[u, u] += r_weight
    # Free response x(k) = x0 + t A x0 + t^2/2 A^2 x0 and its error against the reference.
    ax0 = np.zeros(13)
    ax0[0:3] = rz.T @ x0[6:9]
    ax0[3:6] = x0[9:12]
    ax0[11] = -x0[12]
    a2x0 = np.zeros(13)
    a2x0[5] = -x0[12]
    error = np.empty((n_steps, 12))
    for k in range(n_steps):
        t = dt * (k + 1)
        for i in range(12):
            error[k, i] = x0[i] + t * ax0[i] + t * t / 2.0 * a2x0[i] - x_ref[k, i]
    # Suffix sums over k >= j of e_k and (k - j) dt e_k, for each step j.
    e_m = np.zeros((n_steps + 1, 12))
    e_t = np.zeros((n_steps + 1, 12))
    for j in range(n_steps - 1, -1, -1):
        for i in range(12):
            e_m[j, i] = e_m[j + 1, i] + error[j, i]
            e_t[j, i] = e_t[j + 1, i] + e_m[j + 1, i] * dt
    # gradient_c = sum over k >= j_c of (b_c + (k - j_c) dt a_c)' Q e_k.
    gradient = np.empty(n)
    for v in range(n):
        j, ax = step[v], axis_of[v]
        acc = 0.0
        for i in range(3):
            acc += q[i] * alpha[v, i] * (dt * dt / 2.0 * e_m[j, i] + dt * e_t[j, i])
            acc += q[6 + i] * beta[v, i] * dt * e_m[j, 6 + i]
        acc += q[3 + ax] / mass * (dt * dt / 2.0 * e_m[j, 3 + ax] + dt * e_t[j, 3 + ax])
        acc += q[9 + ax] / mass * dt * e_m[j, 9 + ax]
        gradient[v] = acc
    return hessian, gradient


class ConvexMpc:
    """Stateful solver wrapper: the QP solver's workspaces and the warm start live here, named.

    Before the solver sees it, the QP is scaled per force: u = d z with one d per stance force
    (1 / sqrt of the mean Hessian diagonal of its three components). Because every friction
    row involves one force only, the pyramid rows are unchanged in z and only the f_z bounds
    (divided by d) vary, so no solver-side scaling is needed.
    """

    def __init__(self, robot: RobotConfig, cfg: MpcConfig, *, direct: bool = True):
        self.cfg = cfg
        self.mass_kg = robot.mass_kg
        self.inertia_B = np.diag(robot.inertia_B_kgm2)
        self._inv_inertia_B = inverse_inertia(self.inertia_B)
        self.qp: QpSolver = make_solver(cfg, self._rows, direct=direct)
        self.last_forces_W = np.zeros((cfg.horizon_steps, 4, 3))
        self.last_duals = np.zeros((cfg.horizon_steps, 4, 5))  # per force row, unscaled (force units)
        self.failures = 0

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
        contacts = np.ascontiguousarray(contacts, dtype=np.bool_)
        qp = condense(x0=x0, x_ref=x_ref, r_W=r_W, contacts=contacts, yaw=yaw, q_diag=q_diag,
                      r_weight=self.cfg.r_weight, mass_kg=self.mass_kg, inv_inertia_B=self._inv_inertia_B,
                      dt=self.cfg.step_s)
        if self.last_forces_W.shape[0] != contacts.shape[0]:  # a horizon other than the configured one
            self.last_forces_W = np.zeros((contacts.shape[0], 4, 3))
            self.last_duals = np.zeros((contacts.shape[0], 4, 5))
        forces = np.zeros(self.last_forces_W.size)
        ok = True
        if qp.q.size == 0:  # every foot in the air over the whole horizon
            status, iterations = "no stance", 0
        else:
            cfg = self.cfg
            d, p_scaled, q_scaled, lower, upper = _scaled_qp(qp.P, qp.q, cfg.force_z_min_N, cfg.force_z_max_N)
            # Warm start: the previous plan (primal and dual) shifted by one step, last step repeated.
            x_warm, y_warm = _warm_start(self.last_forces_W, self.last_duals, contacts, qp.columns, d)
            res = self.qp.solve(p_scaled, q_scaled, lower, upper, x_warm, y_warm)
            status, iterations, ok = res.status, res.iterations, res.ok and bool(np.isfinite(res.x).all())
            if ok:
                self.last_duals = _accept(res.x, res.y, d, qp.columns, contacts, cfg.friction_coefficient,
                                          cfg.force_z_min_N, cfg.force_z_max_N, forces)
            else:
                forces = _shifted(self.last_forces_W, contacts).ravel()
                self.failures += 1
        forces = forces.reshape(self.last_forces_W.shape)
        self.last_forces_W = forces
        return MpcSolution(forces_W=forces.copy(), status=status, ok=ok, iterations=iterations,
                           solve_s=time.perf_counter() - start)


@njit(cache=True)
def _shifted(forces_W, contacts):
    """A plan (N, 4, 3) shifted by one step (the last step repeated), swing feet zeroed by contacts (N, 4)."""
    n = forces_W.shape[0]
    out = np.zeros_like(forces_W)
    for k in range(n):
        src = min(k + 1, n - 1)
        for leg in range(4):
            if contacts[k, leg]:
                out[k, leg] = forces_W[src, leg]
    return out


@njit(cache=True)
def _warm_start(last_forces_W, last_duals, contacts, columns, d):
    """The solver's warm start in the scaled variables: x (n,) the previous plan shifted by one step
    (the last step repeated) at this QP's columns, divided by d; y (5 n / 3,) its duals per stance
    force, in the same order, times d."""
    n_steps = last_forces_W.shape[0]
    flat = np.empty(n_steps * 12)
    for k in range(n_steps):
        src = min(k + 1, n_steps - 1)
        for leg in range(4):
            for a in range(3):
                flat[12 * k + 3 * leg + a] = last_forces_W[src, leg, a]
    x = np.empty(columns.size)
    for v in range(columns.size):
        x[v] = flat[columns[v]] / d[v]
    y = np.empty(5 * (columns.size // 3))
    r = 0
    for k in range(n_steps):
        src = min(k + 1, n_steps - 1)
        for leg in range(4):
            if contacts[k, leg]:
                for j in range(5):
                    y[5 * r + j] = last_duals[src, leg, j] * d[3 * r]
                r += 1
    return x, y


@njit(cache=True)
def _accept(x, y, d, columns, contacts, mu, fz_min, fz_max, out_forces):
    """Unscale the solver's solution into out_forces (N * 12,), projected onto the bounds and the pyramid
    exactly (as :func:`project_to_cone`); returns the duals (N, 4, 5) in force units."""
    n_steps = contacts.shape[0]
    out_forces[:] = 0.0
    for v in range(columns.size):
        out_forces[columns[v]] = x[v] * d[v]
    duals = np.zeros((n_steps, 4, 5))
    r = 0
    for k in range(n_steps):
        for leg in range(4):
            base = 12 * k + 3 * leg
            if contacts[k, leg]:
                for j in range(5):
                    duals[k, leg, j] = y[5 * r + j] / d[3 * r]
                r += 1
            project_force(out_forces, base, contacts[k, leg], mu, fz_min, fz_max)
    return duals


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


@njit(cache=True)
def _scaled_qp(P, q, fz_min, fz_max):
    """Per-force scaling u = d z of the QP.

    Returns d (n,), D P D (n, n), D q (n,), and the lower and upper bounds (5n/3,) of
    :func:`~quad.control.pyramid.friction_matrix`'s rows in z (-NO_BOUND: none).
    """
    n = q.size
    n_forces = n // 3
    d = np.empty(n)
    for f in range(n_forces):
        mean_diag = (P[3 * f, 3 * f] + P[3 * f + 1, 3 * f + 1] + P[3 * f + 2, 3 * f + 2]) / 3.0
        d[3 * f] = d[3 * f + 1] = d[3 * f + 2] = 1.0 / np.sqrt(mean_diag)
    p_scaled = np.empty((n, n))
    for row in range(n):
        for col in range(n):
            p_scaled[row, col] = P[row, col] * d[row] * d[col]
    q_scaled = q * d
    lower = np.full(5 * n_forces, -NO_BOUND)
    upper = np.zeros(5 * n_forces)
    for f in range(n_forces):
        lower[5 * f + 4] = fz_min / d[3 * f]
        upper[5 * f + 4] = fz_max / d[3 * f]
    return d, p_scaled, q_scaled, lower, upper
