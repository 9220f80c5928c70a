"""quad.control.qp: DAQP (the MPC's default solver) against OSQP at tight tolerance and the sparse MPC,
on random and captured QPs; its two paths (unconstrained step, daqp.solve) and warm vs cold agree."""

import dataclasses

import numpy as np
import osqp
import pytest
import scipy.sparse as sp
from test_mpc import _problem, _sparse_reference_forces

from quad.config import q_from_set
from quad.control.gait import Gait
from quad.control.mpc import ConvexMpc, condense
from quad.control.mpc_kernels import scaled_qp
from quad.control.pyramid import dense_friction_matrix, friction_matrix
from quad.control.qp import DaqpSolver, OsqpSolver, make_solver
from quad.sampling import draw_q_and_command
from quad.sim.rollout import rollout

OBJECTIVE_RTOL = 1e-6   # DAQP vs OSQP at eps 1e-10, polished (bench/bench_qp.py: within 2e-7 on 2,900 QPs)
ACTIVE_TOL_N = 1e-6     # a row is active when its slack is below this (force units)


def _scaled(params, prob):
    cfg = params.mpc
    qp = condense(**prob, r_weight=cfg.r_weight, mass_kg=params.robot.mass_kg,
                  inertia_B=np.diag(params.robot.inertia_B_kgm2), dt=cfg.step_s)
    d, P, q, lower, upper = scaled_qp(qp.P, qp.q, cfg.force_z_min_N, cfg.force_z_max_N)
    return d, P, q, lower, upper, friction_matrix(q.size // 3, cfg.friction_coefficient).toarray()


def _tight_osqp(P, q, lower, upper, A):
    s = osqp.OSQP()
    s.setup(P=sp.csc_matrix(np.triu(P)), q=q, A=sp.csc_matrix(A), l=lower, u=upper, verbose=False,
            eps_abs=1e-10, eps_rel=1e-10, max_iter=1000000, polishing=True, scaling=10)
    res = s.solve(raise_error=False)
    assert res.info.status == "solved"
    return res.x


def _check_against_reference(params, prob):
    d, P, q, lower, upper, A = _scaled(params, prob)
    res = DaqpSolver(params.mpc.daqp, lambda n: A).solve(P, q, lower, upper, np.zeros(q.size), np.zeros(lower.size))
    assert res.ok, res.status
    ref = _tight_osqp(P, q, lower, upper, A)
    objective = 0.5 * res.x @ P @ res.x + q @ res.x
    objective_ref = 0.5 * ref @ P @ ref + q @ ref
    assert objective <= objective_ref + 1e-9 * abs(objective_ref)
    assert objective == pytest.approx(objective_ref, rel=OBJECTIVE_RTOL)
    d_row = np.repeat(d[::3], 5)

    def active(z):
        ax = A @ z
        return np.minimum(np.abs(upper - ax), np.abs(ax - lower)) * d_row <= ACTIVE_TOL_N

    np.testing.assert_array_equal(active(res.x), active(ref))
    ax = A @ res.x
    assert np.all((ax - upper) * d_row <= 1e-6) and np.all((lower - ax) * d_row <= 1e-6)
    return res


@pytest.mark.parametrize("seed", range(8))
def test_daqp_matches_tight_osqp_on_random_problems(params, seed):
    rng = np.random.default_rng(300 + seed)
    prob = _problem(rng, int(rng.integers(3, 16)))
    _check_against_reference(params, prob)


@pytest.mark.parametrize("seed", range(3))
def test_mpc_with_daqp_matches_sparse_formulation(params, seed):
    """The default MPC (DAQP) against the sparse formulation of test_mpc, solved by OSQP at 1e-10."""
    assert params.mpc.qp_solver == "daqp"
    rng = np.random.default_rng(400 + seed)
    prob = _problem(rng, int(rng.integers(3, 10)))
    sol = ConvexMpc(params.robot, params.mpc).solve(**prob)
    assert sol.ok
    ref = _sparse_reference_forces(prob, params.mpc, params.robot.mass_kg, np.diag(params.robot.inertia_B_kgm2))
    np.testing.assert_allclose(sol.forces_W, ref, atol=1e-4 * max(1.0, np.abs(ref).max()))
    f, swing = sol.forces_W, ~prob["contacts"]
    assert np.all(f[swing] == 0.0)
    mu, fz = params.mpc.friction_coefficient, f[..., 2]
    assert np.all(fz >= params.mpc.force_z_min_N) and np.all(fz <= params.mpc.force_z_max_N)
    assert np.all(np.abs(f[..., :2]) <= mu * fz[..., None])


@pytest.fixture(scope="module")
def captured(params):
    """The MPC's inputs along two short closed-loop rollouts: a collect-style random Q and the reference Q."""
    probs = []
    original = ConvexMpc.solve

    def recording(self, **kw):
        probs.append({k: np.array(v, copy=True) for k, v in kw.items()})
        return original(self, **kw)

    c = params.collect
    q_random, cmd = draw_q_and_command(seed=c.seed, index=3, q_range=c.q_range, vx_range=c.vx_range_mps,
                                       vy_range=c.vy_range_mps)
    ConvexMpc.solve = recording
    try:
        rollout(params=params, q_diag=q_random, command_xy=cmd, duration_s=0.7)
        rollout(params=params, q_diag=np.array(q_from_set(params, "reference")), command_xy=(0.7, -0.3),
                duration_s=0.7)
    finally:
        ConvexMpc.solve = original
    assert len(probs) >= 40
    return probs


def test_daqp_matches_tight_osqp_on_captured_problems(params, captured):
    constrained = 0
    for prob in captured:
        res = _check_against_reference(params, prob)
        constrained += res.iterations > 0
    assert constrained > 0   # some of them reach DAQP (not only the unconstrained step)


def test_unconstrained_step_warm_and_cold_give_the_same_solution(params, captured):
    """DaqpSolver's paths: unconstrained step + DAQP on growing row subsets (the default), + DAQP on every
    row, DAQP alone (warm and cold): one optimum."""
    def rows(n):
        return friction_matrix(n // 3, params.mpc.friction_coefficient).toarray()

    assert params.mpc.daqp.row_rounds > 0
    paths = [DaqpSolver(params.mpc.daqp, rows), DaqpSolver(dataclasses.replace(params.mpc.daqp, row_rounds=0), rows),
             DaqpSolver(params.mpc.daqp, rows, unconstrained_first=False),
             DaqpSolver(params.mpc.daqp, rows, warm=False, unconstrained_first=False)]
    y_prev = None
    for prob in captured:
        _, P, q, lower, upper, _ = _scaled(params, prob)
        y_warm = np.zeros(lower.size) if y_prev is None or y_prev.size != lower.size else y_prev
        out = [s.solve(P, q, lower, upper, np.zeros(q.size), y_warm) for s in paths]
        assert all(r.ok for r in out)
        for r in out[1:]:
            np.testing.assert_allclose(r.x, out[0].x, rtol=0, atol=1e-8 * max(1.0, np.abs(out[0].x).max()))
            np.testing.assert_allclose(r.y, out[0].y, rtol=0, atol=1e-7 * max(1.0, np.abs(out[0].y).max()))
        y_prev = out[0].y


def test_mpc_solves_are_bit_reproducible(params, captured):
    def run():
        mpc = ConvexMpc(params.robot, params.mpc)
        return [mpc.solve(**p).forces_W.tobytes() for p in captured]

    assert run() == run()


def test_infeasible_solve_keeps_previous_plan_and_counts(params):
    """f_z bounds that no force can meet (min > max): DAQP reports infeasible, the plan is shifted."""
    rng = np.random.default_rng(12)
    n = params.mpc.horizon_steps
    prob = _problem(rng, n, all_random_contacts=False)
    prob["contacts"] = Gait.from_config(params.gait, params.ticks_per_mpc).horizon_contacts(0, n)
    mpc = ConvexMpc(params.robot, params.mpc)
    good = mpc.solve(**prob)
    assert good.ok and mpc.failures == 0
    mpc.cfg = dataclasses.replace(params.mpc, force_z_min_N=200.0, force_z_max_N=100.0)
    bad = mpc.solve(**prob)
    assert not bad.ok and bad.status == "primal infeasible" and mpc.failures == 1
    expected = np.concatenate([good.forces_W[1:], good.forces_W[-1:]]) * prob["contacts"][..., None]
    np.testing.assert_array_equal(bad.forces_W, expected)


def test_make_solver_follows_params(params):
    def rows(n):
        return np.zeros((0, n))

    assert isinstance(make_solver(params.mpc, rows), DaqpSolver)
    assert isinstance(make_solver(dataclasses.replace(params.mpc, qp_solver="osqp"), rows), OsqpSolver)
    with pytest.raises(ValueError, match=r"mpc\.qp_solver"):
        make_solver(dataclasses.replace(params.mpc, qp_solver="nope"), rows)


def test_cached_dense_friction_rows_are_the_sparse_rows_and_no_solve_writes_them(params):
    """The MPC's rows come from one array per (forces, mu), shared by the MPC and DAQP (no copy);
    a walk's worth of solves leaves its bytes as built."""
    mu = params.mpc.friction_coefficient
    rows = dense_friction_matrix(30, mu)
    np.testing.assert_array_equal(rows, friction_matrix(30, mu).toarray())
    assert dense_friction_matrix(30, mu) is rows
    mpc = ConvexMpc(params.robot, params.mpc)
    assert mpc._rows(90) is rows
    before = dense_friction_matrix.cache_info().hits
    rollout(params=params, q_diag=np.array(q_from_set(params, "manual")), command_xy=(0.5, 0.2), duration_s=0.5)
    # the solves that ran DAQP took the shared arrays (the others, the unconstrained step kept, need no rows)
    assert dense_friction_matrix.cache_info().hits > before
    for n in range(1, 4 * params.mpc.horizon_steps + 1):
        np.testing.assert_array_equal(dense_friction_matrix(n, mu), friction_matrix(n, mu).toarray())
