import dataclasses
import types

import numpy as np
import pytest

from quad.control.locomotion import body_state
from quad.reference.wbic import Wbic, WbicInput, orientation_error, rotation_from_rpy
from quad.sim.rollout import observe, standing_robot


@pytest.fixture
def standing(params):
    return standing_robot(params)


def _wbic(params, robot):
    return Wbic(params.stance.wbic, mu=params.mpc.friction_coefficient, fz_min=params.mpc.force_z_min_N,
                fz_max=params.mpc.force_z_max_N, torque_limit_Nm=robot.torque_limit_Nm,
                damping_Nms_per_rad=params.robot.joint_damping_Nms_per_rad, free_dof=robot.free_dof,
                leg_dof=robot.dof_idx)


def _input(params, robot, data, contact, forces, **over):
    obs = observe(robot, data, 0, whole_body=True)
    x = body_state(obs, np.asarray(params.robot.com_B_m))
    base = dict(M=obs.M, h=obs.h, J_foot=obs.J_foot_W, qd=obs.qvel, R_WB=obs.R_WB, p_com_W=x[3:6], v_com_W=x[9:12],
                com_W=obs.R_WB @ np.asarray(params.robot.com_B_m), w_W=obs.w_W, contact=contact, forces_W=forces,
                rpy_des=obs.rpy.copy(), p_com_des_W=x[3:6].copy(), v_com_des_W=x[9:12].copy(),
                p_foot_W=obs.p_foot_W, v_foot_W=obs.v_foot_W, p_foot_des_W=obs.p_foot_W.copy(),
                v_foot_des_W=obs.v_foot_W.copy(), q_leg=obs.q, qd_plan=np.zeros(12))
    base.update(over)
    return WbicInput(**base), obs


def _captured_input(c: dict, p_com_des: np.ndarray) -> WbicInput:
    """The WBIC's input of one tick that tick_capture.capture_end_tick recorded (COM target given)."""
    return WbicInput(M=c["M"], h=c["h"], J_foot=c["J_foot_W"], qd=c["qvel"], R_WB=c["R_WB"], p_com_W=c["x"][3:6],
                     v_com_W=c["x"][9:12], com_W=c["com_W"], w_W=c["w_W"], contact=c["contact"],
                     forces_W=c["out_forces_mpc_W"], rpy_des=c["ref"][0:3], p_com_des_W=p_com_des,
                     v_com_des_W=c["ref"][9:12], p_foot_W=c["p_foot_W"], v_foot_W=c["v_foot_W"],
                     p_foot_des_W=c["out_p_des_W"], v_foot_des_W=c["out_v_des_W"], q_leg=c["q"],
                     qd_plan=c["out_qd_plan"])


def _equilibrium_forces(obs, contact):
    """Min-norm stance forces that balance the floating base at rest: J_cf^T f = h_f."""
    stance = np.flatnonzero(contact)
    J_cf = obs.J_foot_W[stance][:, :, :6].reshape(-1, 6)
    f = np.linalg.lstsq(J_cf.T, obs.h[:6], rcond=None)[0]
    forces = np.zeros((4, 3))
    forces[stance] = f.reshape(-1, 3)
    return forces


@pytest.mark.parametrize("internal", [0.0, 3.0])
def test_zero_errors_and_feasible_forces_are_reproduced(params, standing, internal):
    robot, data = standing
    contact = np.ones(4, dtype=bool)
    x0, obs = _input(params, robot, data, contact, np.zeros((4, 3)))
    forces = _equilibrium_forces(obs, contact)
    # Add internal forces (the null space of the base equation): still balanced, another distribution.
    J_cf = obs.J_foot_W[:, :, :6].reshape(-1, 6)
    null = np.linalg.svd(J_cf.T)[2][6:]
    forces = forces + internal * (null[0] + null[1]).reshape(4, 3)
    mu = params.mpc.friction_coefficient
    assert np.all(np.abs(forces[contact][:, :2]) <= mu * forces[contact][:, 2:3])  # inside the cone
    np.testing.assert_allclose(J_cf.T @ forces.ravel(), obs.h[:6], atol=1e-9)  # balances the base
    wbic = _wbic(params, robot)
    for out in (wbic.solve(dataclasses.replace(x0, forces_W=forces)),
                wbic.solve_reference(dataclasses.replace(x0, forces_W=forces))):
        _check_reproduced(out, obs, forces)


def _check_reproduced(out, obs, forces):
    np.testing.assert_allclose(out.forces_W, forces, atol=1e-3)
    # The joint torques produce exactly those forces at rest: tau = h_leg - J_leg^T f.
    J_leg = obs.J_foot_W[:, :, 6:]
    expected = obs.h[6:] - np.einsum("lan,la->n", J_leg, forces)
    np.testing.assert_allclose(out.tau_Nm, expected, atol=2e-3)


def test_cone_and_floating_base_equation_hold_under_large_errors(params, standing):
    robot, data = standing
    rng = np.random.default_rng(4)
    wbic = _wbic(params, robot)
    contact = np.array([True, False, False, True])
    mu, fz_max = params.mpc.friction_coefficient, params.mpc.force_z_max_N
    for _ in range(10):
        x0, obs = _input(params, robot, data, contact, np.zeros((4, 3)))
        forces = _equilibrium_forces(obs, contact) + rng.normal(size=(4, 3)) * 10 * contact[:, None]
        forces[:, 2] = np.clip(forces[:, 2], 5.0, fz_max) * contact
        forces[:, :2] = np.clip(forces[:, :2], -0.5 * mu * forces[:, 2:3], 0.5 * mu * forces[:, 2:3])
        x = dataclasses.replace(x0, forces_W=forces, rpy_des=x0.rpy_des + rng.normal(size=3) * 0.2,
                                p_com_des_W=x0.p_com_des_W + rng.normal(size=3) * 0.05)
        for out in (wbic.solve(x), wbic.solve_reference(x)):
            _check_cone_and_base(out, obs, contact, mu, fz_max)


def _check_cone_and_base(out, obs, contact, mu, fz_max):
    assert out.qp_status == "solved"
    f = out.forces_W[contact]
    tol = 1e-4 * fz_max
    assert np.all(np.abs(f[:, 0]) <= mu * f[:, 2] + tol) and np.all(np.abs(f[:, 1]) <= mu * f[:, 2] + tol)
    assert np.all(f[:, 2] >= -tol) and np.all(f[:, 2] <= fz_max + tol)
    assert np.all(out.forces_W[~contact] == 0.0)
    # Floating-base rows: M qdd + h - J_c^T f = 0 (the base is unactuated).
    J_c = obs.J_foot_W[contact].reshape(-1, 18)
    base_rows = (obs.M @ out.qdd + obs.h - J_c.T @ f.ravel())[:6]
    np.testing.assert_allclose(base_rows, 0.0, atol=1e-6)


def test_orientation_error_is_the_rotation_vector():
    rng = np.random.default_rng(0)
    for _ in range(5):
        rpy = rng.normal(size=3) * 0.5
        R = rotation_from_rpy(rpy)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = 0.7
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R_delta = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
        np.testing.assert_allclose(orientation_error(R_delta @ R, R), angle * axis, atol=1e-9)


def test_compiled_wbic_matches_reference_on_closed_loop_inputs(params):
    """Record the compiled tick's WBIC inputs along a closed-loop walk; the kernel inside it gives what
    Wbic.solve gives and matches the numpy + OSQP reference."""
    from tick_capture import capture_end_tick, clamped_com_target

    from quad.config import q_from_set

    wbic_params = params.with_stance("wbic")
    _, calls = capture_end_tick(wbic_params, q_diag=np.array(q_from_set(params, "manual")), command_xy=(0.4, -0.3),
                                   duration_s=0.8, every=7)
    assert len(calls) >= 50 and all(c["ok"] for c in calls)
    wbic = _wbic(wbic_params, standing_robot(wbic_params)[0])
    for c in calls:
        p_com_des = clamped_com_target(c, params.mpc.position_error_clamp_m)
        x = _captured_input(c, p_com_des)
        fast, ref = wbic.solve(x), wbic.solve_reference(x)
        np.testing.assert_array_equal(fast.tau_Nm, c["out_tau"])
        np.testing.assert_array_equal(fast.forces_W, c["out_forces_W"])
        np.testing.assert_allclose(fast.forces_W, ref.forces_W, atol=2e-3 * params.mpc.force_z_max_N)
        np.testing.assert_allclose(fast.tau_Nm, ref.tau_Nm, atol=0.05)
        np.testing.assert_allclose(fast.qdd[:6], ref.qdd[:6], atol=0.05)


def _wbic_after_stack_plain(x, g, qdd, dq, qd_cmd, n_forces):
    """The WBIC after its task stack, written with small_linalg's matrix products and numpy (the
    kernel's form before its loops were fused): (tau_Nm (12,), forces_W (4, 3), qdd (nv,))."""
    from quad.control.pyramid import project_force
    from quad.control.small_linalg import mv, spd_solve
    from quad.control.wbic.qp import active_set_qp, friction_rows
    from quad.reference.plain import mtm, mtv

    base, nv = int(g.free_dof), x.M.shape[0]
    stance = np.flatnonzero(x.contact)
    J_c = x.J_foot[stance].reshape(-1, nv)
    f_mpc = x.forces_W[stance].ravel()
    residual = mv(x.M, qdd) + x.h
    f_r, d_f = f_mpc.copy(), np.zeros(6)
    if stance.size:
        rhs_ff = np.hstack([J_c[:, base:base + 6].T, residual[base:base + 6, None]])
        sol_ff = spd_solve(np.ascontiguousarray(x.M[base:base + 6, base:base + 6]), rhs_ff)
        A, b_ff = np.ascontiguousarray(sol_ff[:, :n_forces]), sol_ff[:, n_forces].copy()
        WA = A * g.weight_floating_base[:, None]
        H = mtm(A, WA) + float(g.weight_reaction_force) * np.eye(n_forces)
        C, rhs = friction_rows(stance.size, float(g.friction_coefficient), f_mpc, float(g.force_z_min_N),
                               float(g.force_z_max_N))
        d_r, _, ok = active_set_qp(H, mtv(WA, mv(A, f_mpc) - b_ff), C, np.maximum(rhs, 0.0),
                                   int(g.max_qp_iterations))
        f_r = f_mpc + (d_r if ok else np.zeros(n_forces))
        for f in range(stance.size):
            project_force(f_r, 3 * f, True, float(g.friction_coefficient), float(g.force_z_min_N),
                          float(g.force_z_max_N))
        d_f = mv(A, f_r) - b_ff
    qdd_final = qdd.copy()
    qdd_final[base:base + 6] += d_f
    tau_full = mv(x.M, qdd_final) + x.h - mtv(J_c, f_r)
    dof = g.leg_dof
    joint = np.arange(12) % 3
    tau = (tau_full[dof] + g.joint_damping_Nms_per_rad * x.qd_plan + g.kp_joint_Nm_per_rad[joint] * dq[dof]
           + g.kd_joint_Nms_per_rad[joint] * (qd_cmd[dof] - x.qd[dof]))
    forces = np.zeros((4, 3))
    forces[stance] = f_r.reshape(-1, 3)
    return np.minimum(np.maximum(tau, -g.torque_limit_Nm), g.torque_limit_Nm), forces, qdd_final


def test_compiled_wbic_gives_the_bytes_of_its_plain_matrix_form(params):
    """On the inputs of a closed-loop trot, and on the same with all four feet down and forces outside
    the friction cone (the relaxation QP's rows binding), the kernel's fused loops after the task
    stack give the torques, forces and accelerations of the same steps written with matrix
    products, bit for bit."""
    from tick_capture import capture_end_tick, clamped_com_target

    from quad.config import q_from_set
    from quad.control.wbic import stack as ws

    wbic_params = params.with_stance("wbic")
    _, calls = capture_end_tick(wbic_params, q_diag=np.array(q_from_set(params, "reference")),
                                   command_xy=(0.5, 0.3), duration_s=0.8, every=5)
    wbic = _wbic(wbic_params, standing_robot(wbic_params)[0])
    record = wbic.gains[0]
    g = types.SimpleNamespace(**{name: record[name] for name in record.dtype.names})
    stances, active = set(), 0
    four = [dict(c, contact=np.ones(4, dtype=bool), out_forces_mpc_W=c["out_forces_mpc_W"] + [[0.8 * 40.0, 0.0, 40.0]])
            for c in calls[::4]]                       # all feet down, forces outside the cone: the QP's rows bind
    for c in calls + four:
        p_com_des = clamped_com_target(c, params.mpc.position_error_clamp_m)
        x = _captured_input(c, p_com_des)
        xdd, err, xd = ws.task_targets(x.R_WB, x.p_com_W, x.v_com_W, x.w_W, x.contact, x.rpy_des, p_com_des,
                                       x.v_com_des_W, x.p_foot_W, x.v_foot_W, x.p_foot_des_W, x.v_foot_des_W, record)
        *stack, regular = ws.square_stack(x.J_foot, x.R_WB, x.com_W, xdd, err, xd, g.free_dof, g.leg_dof,
                                          ws.MIN_LEG_CONDITIONING)
        assert regular
        fast = wbic.solve(x)
        active += not np.allclose(fast.forces_W, x.forces_W)
        tau, forces, qdd = _wbic_after_stack_plain(x, g, *stack, 3 * int(np.sum(x.contact)))
        assert fast.tau_Nm.tobytes() == tau.tobytes()
        assert fast.forces_W.tobytes() == forces.tobytes()
        assert fast.qdd.tobytes() == qdd.tobytes()
        stances.add(int(np.sum(x.contact)))
    assert {2, 4} <= stances and active >= len(four)


def test_square_stack_equals_the_prioritised_stack_and_hands_over_near_a_singular_leg(params):
    """The closed-form stack gives the prioritised null-space stack's accelerations and joint
    commands (to the pseudo-inverses' damping) along a walk, and declines a near-singular leg."""
    from tick_capture import capture_end_tick, clamped_com_target

    from quad.config import q_from_set
    from quad.control.wbic import stack as ws

    wb = params.stance.wbic
    robot, _ = standing_robot(params)
    leg_dof = robot.dof_idx.ravel()
    ctrl, calls = capture_end_tick(params.with_stance("wbic"), q_diag=np.array(q_from_set(params, "reference")),
                                command_xy=(0.5, 0.3), duration_s=0.6, every=9)
    assert len(calls) > 30
    gains = ctrl.wbic_gains
    for c in calls:
        p_com_des = clamped_com_target(c, params.mpc.position_error_clamp_m)
        xdd, err, xd = ws.task_targets(
            c["R_WB"], c["x"][3:6], c["x"][9:12], c["w_W"], c["contact"], c["ref"][0:3], p_com_des, c["ref"][9:12],
            c["p_foot_W"], c["v_foot_W"], c["out_p_des_W"], c["out_v_des_W"], gains[0])
        *square, regular = ws.square_stack(c["J_foot_W"], c["R_WB"], c["com_W"], xdd, err, xd, robot.free_dof,
                                           leg_dof, ws.MIN_LEG_CONDITIONING)
        general = ws.general_stack(c["M"], c["J_foot_W"], c["R_WB"], c["com_W"], c["contact"], xdd, err, xd,
                                   wb.pinv_damping, robot.free_dof)
        assert regular
        np.testing.assert_allclose(square[0], general[0], atol=1e-2 + 1e-4 * np.abs(general[0]).max())  # qdd
        np.testing.assert_allclose(square[1], general[1], atol=1e-4)                                   # dq
        np.testing.assert_allclose(square[2], general[2], atol=1e-2)                                   # qd_cmd
    J = calls[0]["J_foot_W"].copy()
    J[1, :, robot.dof_idx[1, 2]] = J[1, :, robot.dof_idx[1, 1]]   # FR's calf column = its thigh column: singular
    *_, regular = ws.square_stack(J, calls[0]["R_WB"], calls[0]["com_W"], xdd, err, xd, robot.free_dof, leg_dof,
                                  ws.MIN_LEG_CONDITIONING)
    assert not regular


def _lu_solve(a, b):
    """x with a x = b by Gaussian elimination with partial pivoting of [a | b], written plainly (the
    reference of small_linalg.lu_factor + lu_apply); (x, ok), ok False if a pivot is below 1e-12 of
    the largest entry (then the caller falls back to least squares)."""
    n = b.size
    A = a.copy()
    x = b.copy()
    tol = 1e-12 * max(np.max(np.abs(A)), 1e-300)
    for k in range(n):
        piv = k
        for i in range(k + 1, n):
            if abs(A[i, k]) > abs(A[piv, k]):
                piv = i
        if abs(A[piv, k]) <= tol:
            return x, False
        if piv != k:
            for j in range(n):
                A[k, j], A[piv, j] = A[piv, j], A[k, j]
            x[k], x[piv] = x[piv], x[k]
        for i in range(k + 1, n):
            f = A[i, k] / A[k, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
                x[i] -= f * x[k]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, n):
            s -= A[i, j] * x[j]
        x[i] = s / A[i, i]
    return x, True


def test_lu_factor_then_apply_replays_lu_solve_bit_for_bit():
    """lu_factor + lu_apply give lu_solve's bytes on every right-hand side (pivoting matrices
    included), and fail where it fails."""
    from quad.control.small_linalg import lu_apply, lu_factor

    rng = np.random.default_rng(3)
    for n in (1, 3, 12, 17):
        a = rng.normal(size=(n, n))
        a[0] *= 1e-3                                   # the first pivot is swapped away
        U, piv, F, ok = lu_factor(a)
        assert ok and (n == 1 or np.any(piv != np.arange(n)))
        for _ in range(3):
            b = rng.normal(size=n)
            x, ok_ref = _lu_solve(a, b)
            assert ok_ref and lu_apply(U, piv, F, b).tobytes() == x.tobytes()
    singular = np.ones((4, 4))
    assert not lu_factor(singular)[3] and not _lu_solve(singular, np.ones(4))[1]


def _active_set_reference(H, g, C, b, max_iter):
    """The primal active-set method of quad.control.wbic.qp written plainly: the KKT system built
    and solved afresh (_lu_solve, least squares if it fails) at every iteration."""
    from quad.control.small_linalg import mv

    n, m = g.size, b.size
    d, active = np.zeros(n), np.zeros(m, dtype=bool)
    for it in range(max_iter):
        idx = np.flatnonzero(active)
        k = idx.size
        kkt = np.zeros((n + k, n + k))
        kkt[:n, :n] = H
        kkt[:n, n:] = C[idx].T
        kkt[n:, :n] = C[idx]
        rhs = np.concatenate([-(mv(H, d) + g), np.zeros(k)])
        sol, ok = _lu_solve(kkt, rhs)
        if not ok:
            sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
        step = sol[:n]
        if np.max(np.abs(step)) < 1e-10:
            if k == 0 or np.min(sol[n:]) >= -1e-10:
                return d, it, True
            active[idx[np.argmin(sol[n:])]] = False
            continue
        alpha, blocking = 1.0, -1
        cs, slack = mv(C, step), b - mv(C, d)
        for i in range(m):
            if not active[i] and cs[i] > 1e-12:
                t = max(slack[i], 0.0) / cs[i]
                if t < alpha:
                    alpha, blocking = t, i
        d = d + alpha * step
        if blocking >= 0:
            active[blocking] = True
    return d, max_iter, False


def test_active_set_qp_reusing_its_factorisation_equals_the_plain_method():
    """The WBIC's relaxation QP (one factorisation per active set) against the method refactoring
    at every iteration: the same d, iterations and flag bit for bit, on friction-pyramid problems
    whose optimum has constraints active (several iterations, drops included) and on free ones."""
    from quad.control.wbic.qp import active_set_qp, friction_rows

    rng = np.random.default_rng(11)
    iterations = []
    for trial in range(60):
        n_c = int(rng.integers(1, 5))
        f_ref = np.tile([0.0, 0.0, 40.0], n_c) + rng.normal(0.0, 5.0, 3 * n_c)
        C, rhs = friction_rows(n_c, 0.6, f_ref, 5.0, 150.0)
        A = rng.normal(size=(3 * n_c, 3 * n_c))
        H = A @ A.T + 0.1 * np.eye(3 * n_c)
        g = rng.normal(0.0, 10.0 ** rng.uniform(-1, 3), 3 * n_c)
        d, it, ok = active_set_qp(H, g, C, np.maximum(rhs, 0.0), 30)
        d_ref, it_ref, ok_ref = _active_set_reference(H, g, C, np.maximum(rhs, 0.0), 30)
        assert (d.tobytes(), it, ok) == (d_ref.tobytes(), it_ref, ok_ref), trial
        iterations.append(it)
    assert min(iterations) == 1 and max(iterations) >= 4           # free optima and active sets both seen
