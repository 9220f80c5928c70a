"""The sensor boundary (issue: the controller sees only what a robot's sensors give): the Kalman filter
against the textbook filter, its covariance for any contact sequence, the controller's own model
against the simulator's observation, the sensor models, the delays and motor limits, and rollouts
under the estimator."""

import dataclasses
import gc
import weakref

import mujoco
import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from quad.config import ConfigError, params_from_dict, q_from_set
from quad.config.sensing import EstimationConfig
from quad.estimation import kalman
from quad.estimation.controller_model import ControllerModel
from quad.estimation.low_state import LOW_STATE, quat_to_matrix
from quad.estimation.sensed import SensedController
from quad.reference.estimation import filter_step_reference
from quad.sim.rollout import observe, rollout, standing_robot
from quad.sim.sensors import DelayLine, Sensors, torque_speed_limited
from quad.store.rollout_jobs import rollout_fingerprint

TICK_S = 0.0018
GRAVITY_W = np.array([0.0, 0.0, -9.81])


def _with(params, **sections):
    """params with fields of some sections replaced: _with(p, sensors={"gyro_...": 0.0})."""
    return dataclasses.replace(params, **{name: dataclasses.replace(getattr(params, name), **fields)
                                          for name, fields in sections.items()})


def _estimating(params, **sections):
    return _with(params, estimation={"mode": "estimator", **sections.pop("estimation", {})}, **sections)


QUIET_SENSORS = dict(gyro_noise_radps_per_sqrthz=0.0, gyro_bias_std_radps=0.0, gyro_bias_walk_radps_per_sqrts=0.0,
                     accel_noise_mps2_per_sqrthz=0.0, accel_bias_std_mps2=0.0, accel_bias_walk_mps2_per_sqrts=0.0,
                     imu_tilt_noise_rad=0.0, encoder_resolution_rad=0.0, joint_velocity_noise_radps=0.0,
                     joint_torque_noise_Nm=0.0, foot_force_noise_N=0.0, foot_force_offset_N=0.0)


# --- the filter -----------------------------------------------------------------------------------

def test_the_compiled_filter_is_the_textbook_filter(params):
    rng = np.random.default_rng(0)
    noise = kalman.noise_record(params.estimation, TICK_S)
    filt = kalman.initial_filter(rng.normal(size=3), rng.normal(size=3), rng.normal(size=(4, 3)), params.estimation)
    x, P = filt["x"][0].copy(), filt["P"][0].copy()
    for _ in range(200):
        R_WB = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        args = (R_WB, rng.normal(size=3), GRAVITY_W, rng.normal(size=(4, 3)), rng.normal(size=(4, 3)),
                rng.uniform(0.0, 1.0, 4) * (rng.random(4) > 0.3), TICK_S, 0.01, noise)
        kalman.filter_step(filt, *args)
        x, P = filter_step_reference(x, P, *args)
        np.testing.assert_allclose(filt["x"][0], x, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(filt["P"][0], P, rtol=1e-8, atol=1e-12 * np.abs(P).max())


def _sigma(field: str):
    meta = {f.name: f.metadata for f in dataclasses.fields(EstimationConfig)}[field]
    return st.floats(np.log10(meta["lo"]), np.log10(meta["hi"])).map(lambda e: float(10.0 ** e))


_NOISE_FIELDS = ("accel_noise_mps2", "position_noise_m", "stance_foot_noise_m", "swing_foot_noise_m",
                 "kinematic_position_noise_m", "kinematic_velocity_noise_mps", "kinematic_velocity_z_noise_mps",
                 "foot_height_noise_m", "swing_noise_scale", "initial_position_std_m", "initial_velocity_std_mps")


@settings(max_examples=60, deadline=None)
@given(sigmas=st.fixed_dictionaries({name: _sigma(name) for name in _NOISE_FIELDS}),
       trust=st.lists(st.lists(st.sampled_from([0.0, 0.3, 1.0]), min_size=4, max_size=4), min_size=1, max_size=120))
def test_the_covariance_stays_symmetric_and_positive_definite(params, sigmas, trust):
    cfg = dataclasses.replace(params.estimation, **sigmas)
    noise = kalman.noise_record(cfg, TICK_S)
    filt = kalman.initial_filter(np.zeros(3), np.zeros(3), np.zeros((4, 3)), cfg)
    rng = np.random.default_rng(len(trust))
    for t in trust:
        kalman.filter_step(filt, np.eye(3), rng.normal(size=3), GRAVITY_W, rng.normal(size=(4, 3)),
                           rng.normal(size=(4, 3)), np.array(t), TICK_S, 0.01, noise)
        P = filt["P"][0]
        assert np.array_equal(P, P.T)
        d = np.sqrt(np.diag(P))
        assert np.all(np.isfinite(P)) and np.all(d > 0)
        np.linalg.cholesky(P / np.outer(d, d))      # the correlations: positive definite at any scale


def test_a_standing_robot_is_estimated_where_it_stands(params):
    """At rest with true sensors, the filter holds the base where it is (within a millimetre and a mm/s):
    the robot as placed, before any physics, its feet at their radius on the floor."""
    robot, data = standing_robot(params)
    p = _estimating(params, sensors=QUIET_SENSORS, estimation={"stance_foot_height_m": robot.foot_radius_m})
    sensed = SensedController(p, q_diag=np.array(q_from_set(p, "reference")))
    sensors = Sensors(p, robot, data, seed=0)
    sensed.start(sensors.read(0))
    x = sensed.estimate[0]["x"]
    for tick in range(50):
        sensed.estimate_state(sensors.read(tick))
    p_true = data.qpos[robot.free_qpos:robot.free_qpos + 3]
    assert abs(x[2] - p_true[2]) < 1e-3 and np.linalg.norm(x[0:2] - p_true[0:2]) < 1e-3
    assert np.linalg.norm(x[3:6]) < 1e-3


# --- the controller's model and the boundary ------------------------------------------------------

def test_the_controllers_model_gives_the_simulators_observation_bit_for_bit(params):
    robot, data = standing_robot(params)
    model = ControllerModel(params)
    rng = np.random.default_rng(3)
    for _ in range(5):
        data.qpos[robot.qpos_idx.ravel()] += rng.normal(0.0, 0.2, 12)
        quat = rng.normal(size=4)
        data.qpos[robot.free_qpos + 3:robot.free_qpos + 7] = quat / np.linalg.norm(quat)
        data.qvel[:] = rng.normal(size=robot.model.nv)
        mujoco.mj_forward(robot.model, data)
        truth = observe(robot, data, 0, whole_body=True)
        qp, dv = robot.free_qpos, robot.free_dof
        model.set_state(p_base_W=data.qpos[qp:qp + 3], quat_WB=data.qpos[qp + 3:qp + 7], v_base_W=data.qvel[dv:dv + 3],
                        w_B=data.qvel[dv + 3:dv + 6], q=data.qpos[robot.qpos_idx.ravel()],
                        dq=data.qvel[robot.dof_idx.ravel()])
        mine = model.observe()
        for name in ("M", "h", "J_foot_W", "p_foot_W", "v_foot_W", "p_hip_W", "tau_bias", "R_WB", "rpy", "w_W"):
            assert np.array_equal(getattr(mine, name), getattr(truth, name)), name


def _reachable(root, limit=200_000):
    """Every object reachable from ``root`` through gc referents (a bounded walk)."""
    seen, todo = {id(root): root}, [root]
    while todo and len(seen) < limit:
        for ref in gc.get_referents(todo.pop()):
            if type(ref) in (weakref.ProxyType, weakref.CallableProxyType):
                continue
            if id(ref) not in seen and not isinstance(ref, type):
                seen[id(ref)] = ref
                todo.append(ref)
    return seen.values()


def test_the_controller_holds_nothing_of_the_simulator(params):
    p = _estimating(params)
    robot, data = standing_robot(p)
    sensed = SensedController(p, q_diag=np.array(q_from_set(p, "reference")))
    sensors = Sensors(p, robot, data, seed=0)
    sensed.start(sensors.read(0))
    for tick in range(30):
        tau = sensed.tick(sensors.read(tick), tick, np.array([0.3, 0.0]))
        data.ctrl[robot.actuator_idx.ravel()] = tau
        mujoco.mj_step(robot.model, data)
    sim_objects = {id(data), id(robot.model), id(robot)}
    sim_buffers = [data.qpos, data.qvel, data.xpos, data.M, data.qfrc_bias, data.site_xpos]
    for obj in _reachable(sensed):
        assert id(obj) not in sim_objects
        if isinstance(obj, np.ndarray):
            assert not any(np.shares_memory(obj, b) for b in sim_buffers)
    assert sensed.model.model is not robot.model and np.all(np.isfinite(tau))


def test_the_record_has_the_low_state_fields_and_nothing_else():
    assert [name for name, *_ in LOW_STATE] == ["imu_quaternion", "imu_gyroscope_radps", "imu_accelerometer_mps2",
                                                "q_rad", "dq_radps", "tau_est_Nm", "foot_force_N", "tick"]


# --- sensors, delays, motors ----------------------------------------------------------------------

def test_quiet_sensors_read_the_truth(params):
    p = _estimating(params, sensors=QUIET_SENSORS)
    robot, data = standing_robot(p)
    rec = Sensors(p, robot, data, seed=0).read(7)[0]
    qp, dv = robot.free_qpos, robot.free_dof
    assert np.array_equal(rec["q_rad"], data.qpos[robot.qpos_idx.ravel()]) and rec["tick"] == 7
    np.testing.assert_allclose(rec["imu_quaternion"], data.qpos[qp + 3:qp + 7], atol=1e-12)
    assert np.array_equal(rec["imu_gyroscope_radps"], data.qvel[dv + 3:dv + 6])
    # at rest the accelerometer reads gravity's reaction, up in the trunk frame
    np.testing.assert_allclose(rec["imu_accelerometer_mps2"], quat_to_matrix(data.qpos[qp + 3:qp + 7]).T @ -GRAVITY_W,
                               atol=1e-9)



def test_the_foot_sensors_carry_the_robots_weight_standing(params):
    from quad.control.locomotion import LocomotionController

    p = _estimating(_with(params, gait={"kind": "stand"}), sensors=QUIET_SENSORS)
    robot, data = standing_robot(p)
    controller = LocomotionController(p, q_diag=np.array(q_from_set(p, "reference")), robot=robot)
    for tick in range(150):
        data.ctrl[robot.actuator_idx.ravel()] = controller.step(observe(robot, data, tick, whole_body=True),
                                                                np.zeros(2)).tau_Nm
        mujoco.mj_step(robot.model, data)
    forces = Sensors(p, robot, data, seed=0).read(0)[0]["foot_force_N"]
    weight_N = robot.model.body_subtreemass[0] * 9.81
    assert abs(forces.sum() - weight_N) < 0.05 * weight_N and np.all(forces > 0.1 * weight_N)


def test_sensor_noise_has_its_figures_and_the_seed_fixes_it(params):
    p = _estimating(params)
    s = p.sensors
    robot, data = standing_robot(p)
    readings = [Sensors(p, robot, data, seed=seed).read(0)[0].copy() for seed in range(400)]
    gyro = np.array([r["imu_gyroscope_radps"] for r in readings])
    sigma = np.hypot(s.gyro_noise_radps_per_sqrthz / np.sqrt(TICK_S), s.gyro_bias_std_radps)
    assert 0.85 < gyro.std(axis=0).mean() / sigma < 1.15
    q = np.array([r["q_rad"] for r in readings])
    steps = q / s.encoder_resolution_rad
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    again = Sensors(p, robot, data, seed=5).read(0)[0]
    assert again.tobytes() == readings[5].tobytes()


def test_a_delay_line_returns_what_was_pushed_so_many_ticks_before():
    line = DelayLine(3)
    out = [float(line.push(np.array([float(i)]))[0]) for i in range(8)]
    assert out == [0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0]
    assert [float(DelayLine(0).push(np.array([i]))[0]) for i in (4, 5)] == [4.0, 5.0]


@settings(max_examples=200, deadline=None)
@given(tau=st.floats(-50, 50), omega=st.floats(-40, 40))
def test_a_motor_gives_less_torque_the_faster_it_drives(tau, omega):
    limited = torque_speed_limited(np.array([tau]), np.array([omega]), np.array([23.7]), np.array([30.0]))[0]
    assert abs(limited) <= 23.7 + 1e-12 and (limited == 0 or np.sign(limited) == np.sign(tau))
    if tau * omega > 0:
        assert abs(limited) <= 23.7 * max(0.0, 1 - abs(omega) / 30.0) + 1e-12
    else:
        assert limited == np.clip(tau, -23.7, 23.7)


# --- params ---------------------------------------------------------------------------------------

@pytest.mark.parametrize(("section", "field", "value", "needle"), [
    ("sensors", "gyro_noise_radps_per_sqrthz", -1e-3, "sensors.gyro_noise_radps_per_sqrthz"),
    ("sensors", "foot_force_noise_N", float("nan"), "sensors.foot_force_noise_N"),
    ("estimation", "mode", "kalman", "estimation.mode"),
    ("estimation", "kinematic_position_noise_m", 0.0, "estimation.kinematic_position_noise_m"),
    ("latency", "sensor_ms", 350.0, "latency.sensor_ms + latency.motor_ms"),
    ("latency", "motor_ms", -1.0, "latency.motor_ms"),
    ("sim", "settle_s", 0.5, "estimator does not yet settle"),
])
def test_bad_sensing_params_name_the_field(params_path, section, field, value, needle):
    raw = yaml.safe_load(params_path.read_text())
    raw[section][field] = value
    raw["estimation"]["mode"] = "estimator" if field != "mode" else value
    with pytest.raises(ConfigError, match=needle.replace("+", r"\+")):
        params_from_dict(raw)


def test_under_truth_the_sensing_sections_change_nothing(params):
    noisy = _with(params, sensors={"gyro_noise_radps_per_sqrthz": 0.05}, latency={"sensor_ms": 9.0})
    assert rollout_fingerprint(noisy) == rollout_fingerprint(params)
    assert rollout_fingerprint(_estimating(params)) != rollout_fingerprint(params)
    q = np.array(q_from_set(params, "reference"))
    a = rollout(params=params, q_diag=q, command_xy=(0.3, 0.0), duration_s=0.3, seed=2)
    b = rollout(params=noisy, q_diag=q, command_xy=(0.3, 0.0), duration_s=0.3, seed=2)
    assert a.state.tobytes() == b.state.tobytes() and a.tau_Nm.tobytes() == b.tau_Nm.tobytes()
    assert a.estimated_state is None


# --- rollouts -------------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("command", [(0.5, 0.0), (0.3, -0.3)])
def test_the_robot_walks_on_its_estimate(params, command):
    """2 s with noisy sensors and 1.8 ms each way: no fall, and after the first gait cycle (the trot's
    start from a standstill slips the feet) the base velocity within 0.05 m/s RMS, the height 1 cm."""
    p = _estimating(params)
    r = rollout(params=p, q_diag=np.array(q_from_set(p, "reference")), command_xy=command, duration_s=2.0, seed=1)
    assert not r.fell
    after = slice(p.gait.cycle_segments * p.ticks_per_mpc, None)
    v_err = r.estimate_base_vel_W[after] - r.base_vel_W[after]
    assert np.sqrt(np.mean(np.sum(v_err ** 2, axis=1))) <= 0.05
    assert np.sqrt(np.mean((r.estimate_base_pos_W[after, 2] - r.base_pos_W[after, 2]) ** 2)) <= 0.01
    assert np.linalg.norm(r.state[after, 9:11].mean(axis=0) - command) < 0.15
    again = rollout(params=p, q_diag=np.array(q_from_set(p, "reference")), command_xy=command, duration_s=0.3, seed=1)
    n = len(again.state)
    assert again.state.tobytes() == r.state[:n].tobytes()


# --- quad sim ---------------------------------------------------------------------------------------

def _quad_sim(*argv):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "quad.cli", "sim", *argv], capture_output=True, text=True)


@pytest.mark.parametrize(("argv", "needle"), [
    (["--latency-ms", "2"], "--latency-ms: delays act on sensor records only"),
    (["--estimator", "--latency-ms", "200"], "--latency-ms: latency.sensor_ms + latency.motor_ms"),
    (["--estimator", "--latency-ms", "nan"], "--latency-ms: nan is outside"),
])
def test_quad_sim_refuses_bad_estimator_options_in_one_line(argv, needle):
    done = _quad_sim("--vx", "0.3", "--vy", "0", "--duration", "0.3", *argv)
    assert done.returncode == 2 and needle in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_quad_sim_with_the_estimator_reports_the_estimates_errors():
    import json

    done = _quad_sim("--estimator", "--latency-ms", "3.6", "--vx", "0.3", "--vy", "0", "--duration", "1", "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["estimation"] == "estimator" and summary["latency_ticks"] == [2, 2] and not summary["fell"]
    assert 0 < summary["estimate_velocity_rms_mps"] < 0.1 and 0 < summary["estimate_height_rms_m"] < 0.02


def test_the_estimate_is_in_the_mcap_log_and_the_recording(tmp_path):
    from quad.recording.mcap_log import read_rollout

    log, rrd = tmp_path / "sensed.mcap", tmp_path / "sensed.rrd"
    done = _quad_sim("--estimator", "--vx", "0.3", "--vy", "0", "--duration", "0.5", "--mcap", str(log),
                     "--rrd", str(rrd))
    assert done.returncode == 0, done.stderr
    read = read_rollout(log, 0)
    assert read.meta["estimated"] is True and read.estimate["estimated_state"].shape == read.state.shape
    assert np.abs(read.estimate["estimate_base_vel_W"] - read.estimate["base_vel_W"]).max() < 0.5
    assert rrd.stat().st_size > 0
    truth_log = tmp_path / "truth.mcap"
    assert _quad_sim("--vx", "0.3", "--vy", "0", "--duration", "0.5", "--mcap", str(truth_log)).returncode == 0
    truth = read_rollout(truth_log, 0)
    assert truth.estimate is None and "estimated" not in truth.meta and b"EstimateStep" not in truth_log.read_bytes()


def test_the_load_estimate_behind_the_boundary_follows_a_payload(params):
    """With quiet sensors the controller's own estimate (foot sensors, IMU) finds a 5 kg payload put on
    at 1 s within 0.5 kg from 2.5 s on, and 0 before it; the noisy sensors' zero offsets bias it."""
    from quad.sim.disturbance import with_disturbance

    q = np.array(q_from_set(params, "reference"))
    for sensors, tolerance in ((QUIET_SENSORS, 0.5), ({}, 1.5)):
        p = with_disturbance(_estimating(params, sensors=sensors), payload_kg=5.0, payload_at_s=1.0)
        r = rollout(params=p, q_diag=q, command_xy=(0.4, 0.0), duration_s=3.0, seed=0, estimate_load=True)
        later = r.time_s >= 2.5
        assert not r.fell and r.load_estimated and r.payload_kg[-1] == 5.0
        assert np.all(np.abs(r.load_estimate_kg[later] - 5.0) < tolerance)
        assert np.all(np.abs(r.load_estimate_kg[(r.time_s > 0.5) & (r.time_s < 1.0)]) < tolerance)


def test_a_foots_trust_ramps_at_the_ends_of_its_stance_and_needs_its_sensor(params):
    from quad.estimation.low_state import new_low_state

    sensed = SensedController(_estimating(params), q_diag=np.array(q_from_set(params, "reference")))
    gait = sensed.gait
    record = new_low_state()
    r = record[0]
    r["foot_force_N"] = 100.0
    trust = []
    for tick in range(gait.cycle_ticks):
        r["tick"] = tick
        trust.append(sensed.trusted_feet(r))
    trust = np.array(trust)                                  # (cycle ticks, 4)
    stance = gait.contact(np.arange(gait.cycle_ticks))
    assert np.all(trust[~stance] == 0.0) and np.all(trust[stance] > 0.0) and trust.max() == 1.0
    ramp = params.estimation.contact_ramp * gait.stance_ticks
    for leg in range(4):                                     # symmetric: up over the first, down over the last
        on = trust[stance[:, leg], leg]
        since = gait.ticks_since_touchdown(np.arange(gait.cycle_ticks))[stance[:, leg], leg]
        ordered = on[np.argsort(since)]
        np.testing.assert_allclose(ordered, ordered[::-1])
        assert np.sum(ordered < 1.0) == 2 * int(np.ceil(ramp - 0.5))
    forced = SensedController(_estimating(params, estimation={"contact": "schedule_and_force"}),
                              q_diag=np.array(q_from_set(params, "reference")))
    r["tick"] = int(np.argmax(trust.min(axis=1) == 0.0))    # a tick with some foot in stance
    full = forced.trusted_feet(r)
    r["foot_force_N"] = [100.0, 5.0, 100.0, 5.0]            # FR and RR read no contact
    assert np.array_equal(forced.trusted_feet(r), full * np.array([1.0, 0.0, 1.0, 0.0]))


def test_the_imus_yaw_drifts_with_the_gyros_bias_and_its_tilt_does_not(params):
    p = _estimating(params, sensors={**QUIET_SENSORS, "gyro_bias_std_radps": 0.01})
    robot, data = standing_robot(p)
    sensors = Sensors(p, robot, data, seed=4)
    for tick in range(1000):
        rec = sensors.read(tick)
    R_imu, R_true = quat_to_matrix(rec[0]["imu_quaternion"]), quat_to_matrix(data.qpos[3:7])
    yaw_error = np.arctan2((R_true.T @ R_imu)[1, 0], (R_true.T @ R_imu)[0, 0])
    assert yaw_error == pytest.approx(sensors.gyro_bias[2] * 1000 * TICK_S, rel=1e-6)
    assert abs((R_true.T @ R_imu)[2, 0]) < 1e-9 and abs((R_true.T @ R_imu)[2, 1]) < 1e-9
