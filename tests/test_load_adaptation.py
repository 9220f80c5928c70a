"""Load adaptation: the payload put on and taken off while walking, the online estimate in the loop, Q and
the MPC's mass following it, the (command, load) Q schedule, the CLI's refusals and the log channel."""

from __future__ import annotations

import dataclasses
import itertools
import os
import shutil
import subprocess
import sys

import mujoco
import numpy as np
import polars as pl
import pytest
from tiny_config import REPO

from quad.columns import Q_COLUMNS
from quad.compare.paired_runs import Run, RunOutcome
from quad.config import load_params, q_from_set
from quad.methods.adaptive_validate import settling
from quad.recording.mcap_log import list_rollouts, read_rollout
from quad.sim.disturbance import PayloadSwitch, with_disturbance
from quad.sim.foot_force import _decoded_force_z, foot_mask, vertical_foot_force_N
from quad.sim.rollout import rollout, standing_robot
from quad.store.load_q_table import LoadQSchedule, check_load_q_table
from quad.study.adaptive_tune import load_draws
from quad.study.robust_tune import tune_draws


@pytest.fixture(scope="module")
def params():
    return load_params(REPO / "params.yaml")


def _table(rng, vx, vy, loads) -> pl.DataFrame:
    rows = [{"node_vx": x, "node_vy": y, "load_kg": load,
             **dict(zip(Q_COLUMNS, rng.uniform(0.5, 50.0, 12), strict=True))}
            for load, x, y in itertools.product(loads, vx, vy)]
    return pl.DataFrame(rows)


def _reference(table: pl.DataFrame, vx: float, vy: float, load: float) -> np.ndarray:
    """Trilinear interpolation of log Q written out corner by corner, each axis clamped."""
    axes = [np.unique(table[c].to_numpy()) for c in ("node_vx", "node_vy", "load_kg")]
    point = []
    for axis, value in zip(axes, (vx, vy, load), strict=True):
        value = min(max(value, axis[0]), axis[-1])
        i = min(int(np.searchsorted(axis, value, side="right")) - 1, axis.size - 2) if axis.size > 1 else 0
        f = 0.0 if axis.size == 1 else (value - axis[i]) / (axis[i + 1] - axis[i])
        point.append((i, f, axis))
    out = np.zeros(12)
    for corner in itertools.product((0, 1), repeat=3):
        weight, key = 1.0, []
        for (i, f, axis), c in zip(point, corner, strict=True):
            weight *= f if c else 1.0 - f
            key.append(axis[min(i + c, axis.size - 1)])
        if weight == 0.0:
            continue
        row = table.filter((pl.col("node_vx") == key[0]) & (pl.col("node_vy") == key[1])
                           & (pl.col("load_kg") == key[2]))
        out += weight * np.log(row.select(Q_COLUMNS).to_numpy()[0])
    return np.exp(out)


def test_the_load_schedule_is_trilinear_in_log_q_at_corners_between_and_clamped_outside():
    rng = np.random.default_rng(0)
    table = _table(rng, [-0.5, 0.0, 0.7], [0.0, 0.3], [0.0, 2.5, 10.0])
    schedule = LoadQSchedule(table)
    for row in table.iter_rows(named=True):                       # at every node: the table's Q
        q = schedule(np.array([row["node_vx"], row["node_vy"]]), row["load_kg"])
        np.testing.assert_allclose(q, [row[c] for c in Q_COLUMNS], rtol=1e-12)
    for vx, vy, load in [(0.2, 0.1, 1.0), (-0.3, 0.25, 6.0), (0.69, 0.01, 9.99), (-2.0, 1.0, 40.0), (0.5, -1.0, -3.0)]:
        np.testing.assert_allclose(schedule(np.array([vx, vy]), load), _reference(table, vx, vy, load), rtol=1e-10)
    assert np.all(schedule.q_max() >= table.select(Q_COLUMNS).to_numpy().max(axis=0) * (1 - 1e-12))


def test_a_malformed_load_table_is_refused_naming_the_problem():
    rng = np.random.default_rng(1)
    table = _table(rng, [0.0, 0.5], [0.0, 0.2], [0.0, 5.0])
    with pytest.raises(ValueError, match="load_kg must be finite and >= 0"):
        check_load_q_table(table.with_columns(pl.col("load_kg") - 1.0), "t.parquet")
    with pytest.raises(ValueError, match=r"t.parquet \(load 5 kg\)"):              # a level with a hole
        hole = (pl.col("load_kg") == 5.0) & (pl.col("node_vx") == 0.5) & (pl.col("node_vy") == 0.2)
        check_load_q_table(table.filter(~hole), "t.parquet")
    with pytest.raises(ValueError, match="other velocity nodes"):
        other = table.with_columns(pl.when(pl.col("load_kg") == 5.0).then(pl.col("node_vx") + 0.1)
                                   .otherwise(pl.col("node_vx")).alias("node_vx"))
        check_load_q_table(other, "t.parquet")
    with pytest.raises(ValueError, match="needs a load_kg column"):
        check_load_q_table(table.drop("load_kg"), "t.parquet")


def test_the_compiled_foot_force_is_the_decoded_one_and_pyramids_are_decoded(params):
    robot, data = standing_robot(params)
    is_foot = foot_mask(robot)
    seen = 0
    for _ in range(40):                          # unpowered: the robot lands on its feet and sags
        mujoco.mj_step(robot.model, data)
        if data.ncon:
            seen += 1
            compiled = vertical_foot_force_N(robot.model, data, is_foot)
            assert compiled == pytest.approx(_decoded_force_z(robot.model, data, is_foot), rel=1e-9, abs=1e-9)
    assert seen > 20
    robot.model.opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    mujoco.mj_forward(robot.model, data)
    assert vertical_foot_force_N(robot.model, data, is_foot) == _decoded_force_z(robot.model, data, is_foot)


def test_the_lower_legs_collision_geoms_count_as_feet_and_the_a1_estimate_is_right(params):
    """foot_mask: the foot geoms and every collision geom of the bodies that carry them, nothing
    else. On the packaged A1 a calf capsule reaches the floor beside the foot sphere and carries most
    of the stance force: counted, the estimate reads the payload (counting the spheres alone, it read
    -11 kg at 0 kg)."""
    from quad.cli_checks import on_robot

    robot, _ = standing_robot(params)
    m = robot.model
    mask = foot_mask(robot)
    foot_bodies = set(m.geom_bodyid[robot.foot_geom])
    collides = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
    assert mask[robot.foot_geom].all()
    assert all(mask[g] == (m.geom_bodyid[g] in foot_bodies and bool(collides[g])) or g in robot.foot_geom
               for g in range(m.ngeom))
    a1 = on_robot(params, "a1")
    q = np.array(q_from_set(a1, "reference_a1"))
    for payload_kg in (0.0, 5.0):
        run = rollout(params=with_disturbance(a1, payload_kg=payload_kg) if payload_kg else a1, q_diag=q,
                      command_xy=(0.3, 0.0), duration_s=3.0, estimate_load=True)
        assert not run.fell and abs(run.load_estimate_kg[-1] - payload_kg) < 0.1, (payload_kg, run.load_estimate_kg[-1])


def test_a_payload_switched_on_and_off_restores_the_trunk_exactly(params):
    robot, _ = standing_robot(params)
    model, b = robot.model, robot.base_body
    before = [a.copy() for a in (model.body_mass[b:b + 1], model.body_ipos[b], model.body_inertia[b],
                                 model.body_iquat[b])]
    cfg = with_disturbance(params, payload_kg=4.0, payload_offset_B_m=(0.05, 0.0, 0.03), payload_at_s=0.018,
                           payload_off_s=0.036).sim.disturbance
    switch = PayloadSwitch.plan(robot, cfg, tick_s=params.sim.control_tick_s)
    assert (switch.on_tick, switch.off_tick) == (10, 20)
    np.testing.assert_array_equal(switch.payload_at(25), np.r_[np.zeros(10), np.full(10, 4.0), np.zeros(5)])
    switch.switch(model, 10)
    assert model.body_mass[b] == pytest.approx(before[0][0] + 4.0)
    switch.switch(model, 20)
    after = (model.body_mass[b:b + 1], model.body_ipos[b], model.body_inertia[b], model.body_iquat[b])
    for a, c in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, c)


def test_estimating_the_load_changes_no_byte_of_the_rollout(params):
    q = q_from_set(params, "manual")
    plain = rollout(params=params, q_diag=q, command_xy=(0.5, 0.0), duration_s=0.7)
    watched = rollout(params=params, q_diag=q, command_xy=(0.5, 0.0), duration_s=0.7, estimate_load=True)
    for name in ("state", "forces_W", "tau_Nm", "mpc_q"):
        np.testing.assert_array_equal(getattr(plain, name), getattr(watched, name))
    assert not plain.load_estimated and watched.load_estimated and np.all(plain.load_estimate_kg == 0)
    assert np.abs(watched.load_estimate_kg[-100:]).max() < 0.5      # the unloaded robot reads about 0


def test_the_estimate_follows_a_payload_on_and_off_and_the_mpc_mass_follows_it(params):
    q = q_from_set(params, "manual")
    tick = params.sim.control_tick_s
    on = with_disturbance(params, payload_kg=5.0, payload_offset_B_m=(0.05, 0.0, 0.03), payload_at_s=1.0)
    adapt = dataclasses.replace(on, mpc=dataclasses.replace(on.mpc, adapt_mass=True))
    r = rollout(params=adapt, q_diag=q, command_xy=(0.5, 0.0), duration_s=3.0)
    assert not r.fell and r.load_estimated                                  # adapt_mass turns the estimate on
    t, est = r.time_s, r.load_estimate_kg
    np.testing.assert_array_equal(r.payload_kg, np.where(np.arange(t.size) >= round(1.0 / tick), 5.0, 0.0))
    assert np.abs(est[t < 1.0]).max() < 0.5
    assert np.abs(est[t >= 2.0] - 5.0).max() < 0.5                          # settled within 1 s of the step
    nominal = params.robot.mass_kg
    solve_t = r.mpc_time_s
    assert r.mpc_mass_kg[0] == nominal and r.mpc_mass_kg[solve_t >= 2.0] == pytest.approx(nominal + 5.0, abs=0.5)
    off = with_disturbance(params, payload_kg=5.0, payload_offset_B_m=(0.05, 0.0, 0.03), payload_off_s=1.0)
    r = rollout(params=off, q_diag=q, command_xy=(0.5, 0.0), duration_s=2.2, estimate_load=True)
    assert np.abs(r.load_estimate_kg[(r.time_s > 0.6) & (r.time_s < 1.0)] - 5.0).max() < 0.5
    assert np.abs(r.load_estimate_kg[r.time_s >= 2.0]).max() < 0.5
    fixed = rollout(params=on, q_diag=q, command_xy=(0.5, 0.0), duration_s=0.5)
    assert np.all(fixed.mpc_mass_kg == nominal)                             # without adapt_mass: the model's


def test_a_load_schedule_sets_q_from_the_estimate_and_the_oracle_from_the_payload(params):
    rng = np.random.default_rng(2)
    table = _table(rng, [0.0, 0.6], [0.0], [0.0, 10.0])
    schedule = LoadQSchedule(table)
    loaded = with_disturbance(params, payload_kg=6.0, payload_offset_B_m=(0.0, 0.0, 0.0))
    q0 = schedule(np.array([0.5, 0.0]), 0.0)
    for oracle in (False, True):
        r = rollout(params=loaded, q_diag=q0, command_xy=(0.5, 0.0), duration_s=1.0, load_schedule=schedule,
                    oracle_load=oracle)
        late = r.mpc_time_s >= 0.8
        want = schedule(np.array([0.5, 0.0]), 6.0)
        np.testing.assert_allclose(r.mpc_q[late], np.tile(want, (late.sum(), 1)), rtol=0.05 if not oracle else 1e-12)
        if oracle:
            np.testing.assert_allclose(r.mpc_q[0], want, rtol=1e-12)        # the true payload from the first solve


def test_settling_time_and_bias_of_a_step_trace():
    t = np.arange(0, 5.0, 0.01)
    true = np.where(t >= 2.0, 5.0, 0.0)
    est = np.where(t >= 2.0, 5.0 * (1 - np.exp(-(t - 2.0) / 0.2)), 0.0) + 0.1
    run = Run(params=None, method="x", seed_index=0, seed=0, duration_s=5.0, labels=())
    outcome = RunOutcome(run, False, None, np.zeros(12), 0.0, 0.0,
                         {"tick_time_s": t, "load_estimate_kg": est, "payload_kg": true})
    settle, bias = settling(outcome, at_s=2.0, tolerance_kg=0.5)
    # |5 (1 - exp(-s / 0.2)) + 0.1 - 5| <= 0.5 from s = 0.2 ln(5 / 0.6) on, to the next sample
    assert settle == pytest.approx(0.2 * np.log(5 / 0.6), abs=0.011) and bias == pytest.approx(0.1, abs=1e-3)


def test_load_draws_carry_the_level_and_keep_the_other_disturbances(params):
    base = tune_draws(params)
    five = load_draws(params, 5.0)
    assert (five["payload_kg"] == 5.0).all()
    box = params.robust.disturbances.payload
    for i, axis in enumerate("xyz"):
        col = five[f"payload_{axis}_B_m"]
        assert col.min() >= box.offset_lo_B_m[i] and col.max() <= box.offset_hi_B_m[i]
    for col in ("friction_coefficient", "push_impulse_Ns", "push_time_s", "push_direction_deg"):
        assert five[col].to_list() == base[col].to_list()
    zero = load_draws(params, 0.0)
    assert (zero["payload_kg"] == 0).all() and (zero["payload_x_B_m"] == 0).all()
    np.testing.assert_array_equal(load_draws(params, 2.5)["payload_x_B_m"].to_numpy(), five["payload_x_B_m"].to_numpy())


def _quad(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quad.cli", *args], capture_output=True, text=True, cwd=REPO)


@pytest.mark.parametrize(("args", "message"), [
    (("--payload", "5", "--payload-at", "3"), "--payload-at: 3 s is not within the run"),
    (("--payload", "-1"), "--payload: -1.0 is outside"),
    (("--payload-at", "0.5"), "--payload-at: 0.5 s, but there is no payload"),
    (("--payload", "5", "--payload-at", "0.5", "--payload-off", "0.4"), "--payload-off: 0.4 s is not after"),
])
def test_payload_options_out_of_range_are_one_line_exit_2(args, message):
    from quad.cli import main

    proc = _quad("sim", "--vx", "0.3", "--vy", "0", "--duration", "1", *args)
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert main is not None


def test_the_load_channel_is_in_the_mcap_and_the_rrd(tmp_path):
    mcap, rrd = tmp_path / "run.mcap", tmp_path / "run.rrd"
    sim = _quad("sim", "--vx", "0.3", "--vy", "0", "--duration", "0.8", "--payload", "4", "--payload-at", "0.3",
                "--mcap", str(mcap), "--rrd", str(rrd))
    assert sim.returncode == 0, sim.stderr
    assert list_rollouts(mcap)[0]["load_estimated"] is True
    log = read_rollout(mcap, 0)
    assert log.payload_kg[0] == 0 and log.payload_kg[-1] == 4.0
    assert log.load_estimate_kg[-1] > 1.0 and np.abs(log.load_estimate_kg[log.time_s < 0.3]).max() < 0.5
    rerun = shutil.which("rerun") or os.path.join(os.path.dirname(sys.executable), "rerun")
    env = dict(os.environ, RERUN_ANALYTICS="0")
    printed = subprocess.run([rerun, "rrd", "print", str(rrd)], capture_output=True, text=True, env=env).stdout
    assert "plots/load/estimate_kg" in printed and "plots/load/payload_kg" in printed
