import dataclasses

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from quad.control import srbd
from quad.control.gait import Gait
from quad.control.mpc import ConvexMpc, condense
from quad.control.qp import make_solver
from quad.reference.mpc import condense_reference

INERTIA = np.diag([0.19, 0.49, 0.53])
FEET = np.array([[0.19, 0.14, 0.0], [0.19, -0.14, 0.0], [-0.19, 0.14, 0.0], [-0.19, -0.14, 0.0]])


def _problem(rng, n_steps, all_random_contacts=True):
    x0 = np.concatenate([rng.normal(size=12) * 0.05, [9.81]])
    x0[5] += 0.27
    x_ref = np.zeros((n_steps, 12))
    x_ref[:, 5] = 0.27
    x_ref[:, 9] = rng.uniform(-0.7, 0.7)
    x_ref[:, 10] = rng.uniform(-0.6, 0.6)
    r = FEET[None] - x0[3:6] + rng.normal(size=(n_steps, 4, 3)) * 0.02
    contacts = rng.random((n_steps, 4)) < 0.6 if all_random_contacts else None
    return dict(x0=x0, x_ref=x_ref, r_W=r, contacts=contacts, yaw=rng.uniform(-np.pi, np.pi),
                q_diag=rng.uniform(0.1, 100, 12))


def _strict(params, qp_solver="osqp"):
    """MPC config solved to high accuracy (for comparisons with a reference): OSQP at 1e-9, or DAQP."""
    o = dataclasses.replace(params.mpc.osqp, eps_abs=1e-9, eps_rel=1e-9, max_iter=200000)
    return dataclasses.replace(params.mpc, osqp=o, qp_solver=qp_solver)


@pytest.mark.parametrize("seed", range(6))
def test_condensed_fast_path_equals_plain_construction(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 9))
    prob = _problem(rng, n)
    kw = dict(r_weight=1e-5, mass_kg=15.098, inertia_B=INERTIA, dt=0.0234)
    fast, plain = condense(**prob, **kw), condense_reference(**prob, **kw)
    np.testing.assert_array_equal(fast.columns, plain.columns)
    np.testing.assert_allclose(fast.P, plain.P, rtol=1e-10, atol=1e-12 * np.abs(plain.P).max())
    np.testing.assert_allclose(fast.q, plain.q, rtol=1e-10, atol=1e-12 * np.abs(plain.q).max())


def _sparse_reference_forces(prob, mpc_cfg, mass, inertia):
    """The same MPC in the sparse form: states and all forces as variables, dynamics as equalities,
    swing forces pinned to zero by their bounds. Returns the (N, 4, 3) forces."""
    n = prob["x_ref"].shape[0]
    a_c = srbd.continuous_a(prob["yaw"])
    a_d, b_d = srbd.discretise(a_c, srbd.continuous_b(prob["r_W"], prob["yaw"], mass, inertia), mpc_cfg.step_s)
    nx, nu = 13, 12
    n_var = n * nx + n * nu
    q_state = np.append(prob["q_diag"], 0.0)
    P = sp.diags(np.concatenate([np.tile(q_state, n), np.full(n * nu, mpc_cfg.r_weight)]))
    x_ref = np.hstack([prob["x_ref"], np.zeros((n, 1))])
    q = np.concatenate([-(np.tile(q_state, n) * x_ref.ravel()), np.zeros(n * nu)])
    rows, lo, hi = [], [], []
    for k in range(n):  # x(k+1) - A x(k) - B u(k) = 0, x(0) given
        row = np.zeros((nx, n_var))
        row[:, k * nx:(k + 1) * nx] = np.eye(nx)
        if k > 0:
            row[:, (k - 1) * nx:k * nx] = -a_d
        row[:, n * nx + k * nu:n * nx + (k + 1) * nu] = -b_d[k]
        rows.append(row)
        rhs = a_d @ prob["x0"] if k == 0 else np.zeros(nx)
        lo.append(rhs)
        hi.append(rhs)
    mu = mpc_cfg.friction_coefficient
    for k in range(n):
        for leg in range(4):
            col = n * nx + k * nu + 3 * leg
            on = prob["contacts"][k, leg]
            for coeffs in ([1, 0, -mu], [-1, 0, -mu], [0, 1, -mu], [0, -1, -mu]):
                row = np.zeros((1, n_var))
                row[0, col:col + 3] = coeffs
                rows.append(row)
                lo.append([-np.inf])
                hi.append([0.0])
            row = np.zeros((3, n_var))
            row[:, col:col + 3] = np.eye(3)
            rows.append(row)
            lo.append([-np.inf, -np.inf, mpc_cfg.force_z_min_N] if on else [0.0, 0.0, 0.0])
            hi.append([np.inf, np.inf, mpc_cfg.force_z_max_N] if on else [0.0, 0.0, 0.0])
    A = sp.csc_matrix(np.vstack(rows))
    solver = osqp.OSQP()
    solver.setup(P=sp.csc_matrix(P), q=q, A=A, l=np.concatenate(lo), u=np.concatenate(hi), verbose=False,
                 eps_abs=1e-10, eps_rel=1e-10, max_iter=400000, polishing=True)
    res = solver.solve()
    assert res.info.status == "solved"
    return res.x[n * nx:].reshape(n, 4, 3)


@pytest.mark.parametrize("qp_solver", ["daqp", "osqp"])
@pytest.mark.parametrize("seed", range(4))
def test_condensed_solution_matches_sparse_formulation(params, seed, qp_solver):
    rng = np.random.default_rng(100 + seed)
    prob = _problem(rng, int(rng.integers(3, 8)))
    cfg = _strict(params, qp_solver)
    mpc = ConvexMpc(params.robot, cfg)
    sol = mpc.solve(**prob)
    assert sol.ok
    ref = _sparse_reference_forces(prob, cfg, params.robot.mass_kg, np.diag(params.robot.inertia_B_kgm2))
    np.testing.assert_allclose(sol.forces_W, ref, atol=1e-3 * max(1.0, np.abs(ref).max()))


@pytest.mark.parametrize("qp_solver", ["daqp", "osqp"])
def test_solution_respects_cone_bounds_and_swing(params, qp_solver):
    """Closed-loop-like problems at the default accuracy (OSQP's is loose)."""
    rng = np.random.default_rng(7)
    gait = Gait.from_config(params.gait, params.ticks_per_mpc)
    mpc = ConvexMpc(params.robot, dataclasses.replace(params.mpc, qp_solver=qp_solver))
    mu, fz_max = params.mpc.friction_coefficient, params.mpc.force_z_max_N
    for i in range(40):
        prob = _problem(rng, params.mpc.horizon_steps, all_random_contacts=False)
        prob["contacts"] = gait.horizon_contacts(13 * i, params.mpc.horizon_steps)
        sol = mpc.solve(**prob)
        assert sol.ok, sol.status
        f = sol.forces_W
        swing = ~prob["contacts"]
        assert np.all(f[swing] == 0.0)
        fz = f[..., 2]
        assert np.all(fz >= params.mpc.force_z_min_N) and np.all(fz <= fz_max)
        assert np.all(np.abs(f[..., 0]) <= mu * fz)
        assert np.all(np.abs(f[..., 1]) <= mu * fz)
        assert np.all(fz[prob["contacts"]].sum() > 0)


def test_fused_plan_gives_the_bytes_of_the_step_by_step_solve(params):
    """ConvexMpc's one compiled call (build, scale, unconstrained step, row check, unscaling) against
    the same steps one call each (fused=False), over a closed-loop-like sequence (warm starts carried)
    whose solves take both ways: the unconstrained step kept, and DAQP on the violated rows."""
    rng = np.random.default_rng(21)
    gait = Gait.from_config(params.gait, params.ticks_per_mpc)
    fused, steps = ConvexMpc(params.robot, params.mpc), ConvexMpc(params.robot, params.mpc, fused=False)
    assert fused.fused and not steps.fused
    kinds = set()
    for i in range(60):
        prob = _problem(rng, params.mpc.horizon_steps, all_random_contacts=False)
        prob["contacts"] = gait.horizon_contacts(13 * i, params.mpc.horizon_steps)
        if i % 3 == 0:   # a hard push sideways: forces at the pyramid's edge
            prob["x_ref"][:, 10] = rng.choice([-1.0, 1.0]) * 3.0
        if i == 30:
            prob["contacts"][:] = False
        a, b = fused.solve(**prob), steps.solve(**prob)
        assert a.forces_W.tobytes() == b.forces_W.tobytes(), i
        assert (a.status, a.ok, a.iterations) == (b.status, b.ok, b.iterations), i
        assert fused.last_duals.tobytes() == steps.last_duals.tobytes(), i
        kinds.add("no stance" if a.status == "no stance" else "daqp" if a.iterations else "unconstrained")
    assert kinds == {"no stance", "daqp", "unconstrained"}


def test_failed_solve_keeps_previous_forces_and_counts(params):
    """OSQP stopped after one iteration (DAQP's infeasible case: tests/test_qp.py)."""
    rng = np.random.default_rng(9)
    prob = _problem(rng, params.mpc.horizon_steps, all_random_contacts=False)
    prob["contacts"] = np.ones((params.mpc.horizon_steps, 4), dtype=bool)
    cfg = dataclasses.replace(params.mpc, qp_solver="osqp")
    mpc = ConvexMpc(params.robot, cfg)
    good = mpc.solve(**prob)
    assert good.ok and mpc.failures == 0
    starved = dataclasses.replace(cfg, osqp=dataclasses.replace(params.mpc.osqp, max_iter=1, check_termination=1))
    mpc.cfg = starved
    mpc.qp = make_solver(starved, mpc._rows)
    prob["x0"] = prob["x0"] + 0.05
    bad = mpc.solve(**prob)
    assert not bad.ok and mpc.failures == 1
    np.testing.assert_array_equal(bad.forces_W[:-1], good.forces_W[1:])


def test_compiled_warm_start_and_unscaling_match_numpy():
    """mpc_kernels.warm_start and mpc_kernels.accept against the numpy expressions they replace (shift by one
    step, boolean-mask gather and scatter, project_to_cone)."""
    from quad.control.mpc import project_to_cone
    from quad.control.mpc_kernels import accept, stance_columns, warm_start

    rng = np.random.default_rng(5)
    n_steps, mu = 15, 0.6
    for _ in range(5):
        contacts = rng.random((n_steps, 4)) < 0.5
        columns = stance_columns(contacts)
        np.testing.assert_array_equal(columns, np.flatnonzero(np.repeat(contacts.ravel(), 3)))
        d = np.repeat(rng.uniform(0.5, 2.0, columns.size // 3), 3)
        last_f, last_y = rng.normal(size=(n_steps, 4, 3)), rng.normal(size=(n_steps, 4, 5))
        x_w, y_w = warm_start(last_f, last_y, contacts, columns, d)
        shifted = np.concatenate([last_f[1:], last_f[-1:]])
        shifted_y = np.concatenate([last_y[1:], last_y[-1:]])[contacts]
        np.testing.assert_array_equal(x_w, shifted.reshape(-1)[columns] / d)
        np.testing.assert_array_equal(y_w, (shifted_y * d[::3, None]).ravel())
        x, y = rng.normal(0.0, 50.0, columns.size), rng.normal(size=5 * (columns.size // 3))
        forces = np.empty(n_steps * 12)
        duals = accept(x, y, d, columns, contacts, mu, 0.0, 150.0, forces)
        expected = np.zeros(n_steps * 12)
        expected[columns] = x * d
        np.testing.assert_array_equal(forces, project_to_cone(expected, mu, 0.0, 150.0, contacts))
        expected_duals = np.zeros((n_steps, 4, 5))
        expected_duals[contacts] = y.reshape(-1, 5) / d[::3, None]
        np.testing.assert_array_equal(duals, expected_duals)


def test_direct_osqp_calls_equal_the_public_wrapper(params):
    """OsqpSolver straight to OSQP's extension (the pinned version) gives the same solves, bit for bit,
    as its public update / solve (direct=False), along a gait's sequence of problems that reuses the
    workspaces (the update path), a failed solve included."""
    cfg = dataclasses.replace(params.mpc, qp_solver="osqp")

    def run(direct):
        rng = np.random.default_rng(11)
        gait = Gait.from_config(params.gait, params.ticks_per_mpc)
        mpc = ConvexMpc(params.robot, cfg, direct=direct)
        assert mpc.qp.direct == direct
        out = []
        for i in range(30):
            prob = _problem(rng, params.mpc.horizon_steps, all_random_contacts=False)
            prob["contacts"] = gait.horizon_contacts(13 * i, params.mpc.horizon_steps)
            if i == 20:
                prob["x0"] = prob["x0"] * np.nan
            sol = mpc.solve(**prob)
            out.append((sol.forces_W.tobytes(), sol.status, sol.iterations))
        return out, mpc.failures

    direct = run(True)
    assert direct[1] == 1
    assert direct == run(False)
