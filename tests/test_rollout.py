import dataclasses

import mujoco
import numpy as np
import pytest

from quad.config import q_from_set
from quad.control.locomotion import LocomotionController
from quad.sim.disturbance import with_disturbance
from quad.sim.rollout import observe, rollout, rollout_ticks, standing_robot


@pytest.fixture(scope="module")
def walk(params):
    q = np.array(q_from_set(params, "reference"))
    return rollout(params=params, q_diag=q, command_xy=(0.5, -0.3), duration_s=1.0)


def test_same_inputs_same_bytes(params, walk):
    q = np.array(q_from_set(params, "reference"))
    again = rollout(params=params, q_diag=q, command_xy=(0.5, -0.3), duration_s=1.0)
    for field in dataclasses.fields(walk):
        if field.name in ("wall_s", "mpc_solve_s", "mpc_solve_s_tick"):  # timings
            continue
        a, b = getattr(walk, field.name), getattr(again, field.name)
        if isinstance(a, np.ndarray):
            assert a.tobytes() == b.tobytes(), field.name
        else:
            assert a == b, field.name


def test_plain_dispatch_gives_the_same_bytes(params, walk, monkeypatch):
    """QUAD_PLAIN_DISPATCH=1 (numba's per-call dispatch instead of the bound entry points) runs the
    same machine code: the same rollout bytes."""
    monkeypatch.setenv("QUAD_PLAIN_DISPATCH", "1")
    plain = rollout(params=params, q_diag=np.array(q_from_set(params, "reference")), command_xy=(0.5, -0.3),
                    duration_s=1.0)
    for name in ("state", "tau_Nm", "forces_W", "q", "qd", "p_foot_W", "foothold_W"):
        assert getattr(plain, name).tobytes() == getattr(walk, name).tobytes(), name


def test_fused_tick_calls_give_the_same_bytes(params, walk):
    """The rollout's two compiled calls a tick (quad.sim.loop_kernels) against the kernels they join,
    one call each (fused=False): the same rollout, bit for bit, and the same on a fall."""
    q = np.array(q_from_set(params, "reference"))
    apart = rollout(params=params, q_diag=q, command_xy=(0.5, -0.3), duration_s=1.0, fused=False)
    for field in dataclasses.fields(walk):
        a, b = getattr(walk, field.name), getattr(apart, field.name)
        if field.name in ("wall_s", "mpc_solve_s", "mpc_solve_s_tick"):  # timings
            continue
        assert (a.tobytes() == b.tobytes()) if isinstance(a, np.ndarray) else (a == b), field.name
    weak = np.full(12, 1e-3)
    falls = [rollout(params=params, q_diag=weak, command_xy=(0.7, 0.6), duration_s=2.0, fused=f) for f in (True, False)]
    assert falls[0].fell and falls[0].fall_time_s == falls[1].fall_time_s
    assert falls[0].state.tobytes() == falls[1].state.tobytes()


def test_ticks_between_mpc_solves_in_one_call_give_the_same_bytes(params, walk, monkeypatch):
    """The ticks between two MPC solves in one compiled call that steps MuJoCo through its C function
    (loop_kernels.run_ticks, quad.sim.native_step) against one tick a time stepped from Python
    (interval=False): the same bytes, walking, under a command profile with a Q schedule, and on a fall."""
    import quad.sim.rollout as rollout_module
    from quad.sim import native_step
    from quad.sim.profile import ramp

    assert native_step.MJ_STEP is not None                      # the mujoco wheel ships libmujoco.so
    used = []
    by_interval = rollout_module._run_by_interval
    monkeypatch.setattr(rollout_module, "_run_by_interval", lambda *a: used.append(1) or by_interval(*a))
    q = np.array(q_from_set(params, "reference"))

    def pair(duration_s=1.0, **kw):
        return [rollout(params=params, duration_s=duration_s, interval=i, **kw) for i in (True, False)]

    runs = {"walk": pair(q_diag=q, command_xy=(0.5, -0.3)),
            "profile": pair(q_diag=q, command_xy=(0.0, 0.0), duration_s=2.0, profile=ramp(),
                            q_schedule=lambda v: q * (1.0 + 0.2 * abs(float(v[0])))),
            "fall": pair(q_diag=np.full(12, 1e-3), command_xy=(0.7, 0.6), duration_s=2.0),
            # a push (returns to Python at its first and last tick) and a payload put on and taken off
            "push": [rollout(params=with_disturbance(params, push_impulse_Ns=25.0, push_time_s=0.41,
                                                     push_duration_s=0.1, push_random_direction=True),
                             q_diag=q, command_xy=(0.3, 0.0), duration_s=1.5, seed=7, interval=i)
                     for i in (True, False)],
            "payload": [rollout(params=with_disturbance(params, payload_kg=6.0, payload_at_s=0.3, payload_off_s=1.1),
                                q_diag=q, command_xy=(0.0, 0.2), duration_s=1.5, interval=i) for i in (True, False)]}
    assert len(used) == 5
    assert runs["fall"][0].fell and not any(runs[k][0].fell for k in ("walk", "profile", "push", "payload"))
    assert list(runs["payload"][0].payload_kg[[0, 300, 700]]) == [0.0, 6.0, 0.0]
    for name, (a, b) in runs.items():
        for field in dataclasses.fields(a):
            x, y = getattr(a, field.name), getattr(b, field.name)
            if field.name in ("wall_s", "mpc_solve_s", "mpc_solve_s_tick"):
                continue
            assert (x.tobytes() == y.tobytes()) if isinstance(x, np.ndarray) else (x == y), (name, field.name)
    assert runs["walk"][0].state.tobytes() == walk.state.tobytes()


def test_bound_tick_reads_the_command_in_place_and_refuses_a_reset(params):
    """A bound tick reads the command array's contents at every call (a command written into it
    takes effect at the next tick) and refuses to run after the controller was reset."""
    from quad.control.locomotion import TickBuffers

    robot, data = standing_robot(params)
    q = np.array(q_from_set(params, "reference"))
    obs = observe(robot, data, 0, whole_body=True)
    outs = []
    for late_command in (False, True):
        ctrl = LocomotionController(params, q_diag=q, robot=robot)
        buf = TickBuffers.empty(robot.model.nv)
        v_cmd_W = np.array([0.0, 0.0, 0.0]) if late_command else np.array([0.4, 0.1, 0.0])
        tick = ctrl.bind(obs, buf, v_cmd_W)
        v_cmd_W[:2] = [0.4, 0.1]
        tick(0)
        outs.append(buf.packed.tobytes())
    assert outs[0] == outs[1]
    ctrl.reset(obs)
    with pytest.raises(RuntimeError, match="reset"):
        tick(1)


def test_starts_standing_and_runs_whole_cycles(params, walk):
    assert len(walk.time_s) == rollout_ticks(params, 1.0)
    assert len(walk.time_s) % (params.gait.cycle_segments * params.ticks_per_mpc) == 0
    x0 = walk.state[0]
    assert x0[5] == pytest.approx(params.mpc.desired_height_m, abs=2e-3)
    assert np.abs(x0[[0, 1, 2, 6, 7, 8, 9, 10, 11]]).max() < 1e-6
    assert walk.mpc_state.shape == (len(walk.time_s) // params.ticks_per_mpc, 12)
    np.testing.assert_array_equal(walk.mpc_state, walk.state[:: params.ticks_per_mpc])


def test_swing_feet_carry_no_force_and_cone_holds(params, walk):
    swing = ~walk.contact
    assert swing.any()
    assert np.all(walk.forces_W[swing] == 0.0)
    f = walk.forces_W[walk.contact]
    mu = params.mpc.friction_coefficient
    assert np.all(np.abs(f[:, 0]) <= mu * f[:, 2]) and np.all(np.abs(f[:, 1]) <= mu * f[:, 2])
    assert np.all(f[:, 2] <= params.mpc.force_z_max_N)


def test_joint_torques_within_actuator_limits(params, walk):
    robot, _ = standing_robot(params)
    assert np.all(np.abs(walk.tau_Nm) <= robot.torque_limit_Nm + 1e-12)
    np.testing.assert_allclose(robot.torque_limit_Nm, np.tile([23.7, 23.7, 45.43], 4))


def test_fall_ends_rollout_early(params):
    tight = dataclasses.replace(params, sim=dataclasses.replace(params.sim, fall_height_m=0.35))
    r = rollout(params=tight, q_diag=np.array(q_from_set(params, "reference")), command_xy=(0, 0), duration_s=1.0)
    assert r.fell and r.fall_time_s == 0.0 and len(r.time_s) == 1
    assert r.planned_duration_s == pytest.approx(rollout_ticks(params, 1.0) * params.sim.control_tick_s)


def test_bad_command_is_rejected(params):
    with pytest.raises(ValueError, match="command_xy"):
        rollout(params=params, q_diag=np.ones(12), command_xy=(float("nan"), 0.0), duration_s=0.5)


def test_controller_step_is_deterministic_and_does_not_alias(params):
    robot, data = standing_robot(params)
    q = np.array(q_from_set(params, "reference"))
    obs = observe(robot, data, 0, whole_body=params.control.stance == "wbic")
    outs = []
    for _ in range(2):
        ctrl = LocomotionController(params, q_diag=q, robot=robot)
        outs.append(ctrl.step(obs, np.array([0.3, 0.1])))
    for field in dataclasses.fields(outs[0]):
        a, b = getattr(outs[0], field.name), getattr(outs[1], field.name)
        assert np.array_equal(a, b), field.name
    # Observation arrays are copies, not views of MjData.
    sim_buffers = [data.qpos, data.qvel, data.xmat, data.site_xpos, data.xpos, data.qfrc_bias, data.M]
    for field in dataclasses.fields(obs):
        value = getattr(obs, field.name)
        if isinstance(value, np.ndarray):
            assert not any(np.shares_memory(value, buf) for buf in sim_buffers), field.name
    before = obs.p_foot_W.copy()
    mujoco.mj_step(robot.model, data)
    np.testing.assert_array_equal(obs.p_foot_W, before)
    # Outputs do not alias the controller's own state.
    st = ctrl.state
    for field in dataclasses.fields(outs[1]):
        value = getattr(outs[1], field.name)
        if isinstance(value, np.ndarray):
            for mem in (st.forces_W, st.liftoff_W, st.p_xy_des_W):
                assert not np.shares_memory(value, mem), field.name


def test_observation_frames(params):
    robot, data = standing_robot(params)
    data.qvel[3:6] = [0.0, 0.0, 0.5]  # body-frame yaw rate
    data.qpos[3:7] = [np.cos(0.3), np.sin(0.3), 0.0, 0.0]  # rolled 0.6 rad about x
    mujoco.mj_forward(robot.model, data)
    obs = observe(robot, data, 0)
    assert obs.rpy[0] == pytest.approx(0.6)
    # world-frame angular velocity = R * body-frame
    np.testing.assert_allclose(obs.w_W, obs.R_WB @ np.array([0.0, 0.0, 0.5]))
    # foot Jacobian reproduces foot velocities
    v_from_jacobians = obs.J_base_W @ obs.qvel_base + (obs.J_leg_W @ obs.qd.reshape(4, 3, 1))[..., 0]
    np.testing.assert_allclose(obs.v_foot_W, v_from_jacobians, atol=1e-12)


def test_compiled_tick_matches_the_numpy_reference(params):
    """The leg control inside tick_kernel.end_tick against swing.py + stance.py composed in numpy,
    along a J^T f walk."""
    from tick_capture import capture_end_tick

    from quad.reference.locomotion import reference_leg_control

    jtf = params.with_stance("jtf")
    ctrl, calls = capture_end_tick(jtf, q_diag=np.array(q_from_set(params, "reference_jtf")), command_xy=(0.5, 0.3),
                                   duration_s=0.5, every=5)
    assert len(calls) > 40
    template = observe(*standing_robot(params), 0)
    for c in calls:
        assert np.array_equal(c["contact"], c["since_touchdown"] < ctrl.gait.stance_ticks)
        np.testing.assert_array_equal(c["out_forces_mpc_W"], c["plan_forces_W"] * c["contact"][:, None])
        np.testing.assert_array_equal(c["out_forces_W"], c["out_forces_mpc_W"])  # jtf: the MPC's forces in use
        obs = dataclasses.replace(template, p_foot_W=c["p_foot_W"], v_foot_W=c["v_foot_W"], p_hip_W=c["p_hip_W"],
                                  R_WB=c["R_WB"], J_leg_W=c["J_leg_W"], J_base_W=c["J_base_W"], qd=c["qd"],
                                  tau_bias=c["tau_bias"])
        ctrl.state.liftoff_W = c["liftoff_W"]
        tau, p_des, foothold = reference_leg_control(ctrl, obs, c["v_cmd_W"], c["x"], c["out_forces_mpc_W"],
                                                     c["since_touchdown"])
        np.testing.assert_allclose(c["out_tau"], tau, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(c["out_p_des_W"], p_des, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(c["out_foothold_W"], foothold, rtol=1e-9, atol=1e-12)


def test_compiled_observation_matches_mujoco_functions(params):
    """observe (one compiled call on MjData's arrays) equals observe_reference (mj_jacSite,
    mj_fullM, numpy) on random states, right after mj_forward and after an mj_step."""
    from quad.reference.plain import observe_reference

    robot, data = standing_robot(params)
    rng = np.random.default_rng(3)
    qpos0 = data.qpos.copy()
    for trial in range(6):
        data.qpos[:] = qpos0
        data.qpos[:3] += rng.normal(0.0, 0.05, 3)
        quat = rng.normal(size=4)
        data.qpos[3:7] = quat / np.linalg.norm(quat)
        data.qpos[7:] += rng.normal(0.0, 0.3, 12)
        data.qvel[:] = rng.normal(0.0, 1.0, robot.model.nv)
        mujoco.mj_forward(robot.model, data)
        if trial % 2:
            data.ctrl[:] = rng.normal(0.0, 5.0, robot.model.nu)
            mujoco.mj_step(robot.model, data)
        fast, ref = observe(robot, data, 7, whole_body=True), observe_reference(robot, data, 7, whole_body=True)
        for field in dataclasses.fields(ref):
            if field.name == "packed":   # the compiled observation's record, behind its other fields
                continue
            a, b = getattr(fast, field.name), getattr(ref, field.name)
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=field.name)
    slim = observe(robot, data, 0)
    assert slim.M is None and slim.J_foot_W is None


def test_rollout_loop_equals_the_step_api(params):
    """rollout's in-place loop (one observation and one output buffer refilled each tick) gives the
    same bytes as a plain loop over observe + LocomotionController.step (fresh objects each tick)."""
    q = np.array(q_from_set(params, "reference"))
    fast = rollout(params=params, q_diag=q, command_xy=(0.3, 0.2), duration_s=0.5)
    robot, data = standing_robot(params)
    ctrl = LocomotionController(params, q_diag=q, robot=robot)
    states, taus = [], []
    for tick in range(len(fast.time_s)):
        out = ctrl.step(observe(robot, data, tick, whole_body=True), np.array([0.3, 0.2]))
        data.ctrl[robot.actuator_idx.ravel()] = out.tau_Nm
        states.append(out.state)
        taus.append(out.tau_Nm)
        mujoco.mj_step(robot.model, data)
    np.testing.assert_array_equal(np.array(states), fast.state)
    np.testing.assert_array_equal(np.array(taus), fast.tau_Nm)


def test_compiled_mpc_problem_matches_the_numpy_reference(params):
    """tick_kernel.mpc_problem (the MPC's x0, references, moment arms and contact table) against
    quad.reference.locomotion.mpc_problem_reference at every solve of a walk that turns the corner of
    the gait cycle many times."""
    from quad.control import locomotion
    from quad.reference.locomotion import mpc_problem_reference

    seen = []
    original = locomotion.BoundTick.solve_mpc

    def solve(self, tick):
        expected = mpc_problem_reference(self.controller, self._packed_obs, tick, self.buf.state, self.v_cmd_W,
                                         self.buf.reference)
        captured = {}
        real_solve = self.controller.mpc.solve

        def capture(**kw):
            captured.update({k: np.array(v) for k, v in kw.items()})
            return real_solve(**kw)

        self.controller.mpc.solve = capture
        try:
            original(self, tick)
        finally:
            del self.controller.mpc.solve
        seen.append((expected, captured))

    try:
        locomotion.BoundTick.solve_mpc = solve
        rollout(params=params, q_diag=np.array(q_from_set(params, "reference")), command_xy=(0.6, -0.4),
                duration_s=0.8)
    finally:
        locomotion.BoundTick.solve_mpc = original
    assert len(seen) > 20
    for expected, got in seen:
        for name in ("x0", "x_ref", "r_W"):
            np.testing.assert_allclose(got[name], expected[name], rtol=0, atol=1e-14, err_msg=name)
        np.testing.assert_array_equal(got["contacts"], expected["contacts"])


def test_packed_and_unpacked_controller_paths_agree(params):
    """A step on an observation whose arrays are views of its buffer (the compiled kernels take the
    buffers) equals a step on the same values in separate arrays (they take the arrays); an
    observation edited with dataclasses.replace is not mistaken for a packed one."""
    from quad.control.locomotion import TickBuffers, _packed

    robot, data = standing_robot(params)
    q = np.array(q_from_set(params, "reference"))
    packed = observe(robot, data, 0, whole_body=True)
    loose = dataclasses.replace(packed, **{f.name: getattr(packed, f.name).copy() for f in dataclasses.fields(packed)
                                           if isinstance(getattr(packed, f.name), np.ndarray)})
    assert _packed(packed, TickBuffers.empty(robot.model.nv))
    assert not _packed(loose, TickBuffers.empty(robot.model.nv))
    outs = []
    for obs in (packed, loose):
        ctrl = LocomotionController(params, q_diag=q, robot=robot)
        outs.append([ctrl.step(dataclasses.replace(obs, tick=t), np.array([0.3, -0.2])) for t in range(15)])
    for a, b in zip(*outs, strict=True):
        for field in dataclasses.fields(a):
            np.testing.assert_array_equal(getattr(a, field.name), getattr(b, field.name), err_msg=field.name)
