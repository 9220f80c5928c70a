"""Disturbances (quad.sim.disturbance, sim.disturbance): payload, ground friction, pushes; all off by default."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quad.config import load_params
from quad.sim import disturbance
from quad.sim.rollout import rollout, simulated_robot, standing_robot
from tests.tiny_config import REPO


@pytest.fixture(scope="module")
def params():
    return load_params(REPO / "params.yaml")


def _with(params, **fields):
    d = dataclasses.replace(params.sim.disturbance, **fields)
    return dataclasses.replace(params, sim=dataclasses.replace(params.sim, disturbance=d))


def test_defaults_are_off(params):
    assert disturbance.is_off(params.sim.disturbance)


def test_payload_adds_its_mass_to_the_simulated_total(params):
    base_robot, _ = standing_robot(params)
    m0, com0 = base_robot.model.body_subtreemass[0], base_robot.model.body_ipos[base_robot.base_body].copy()
    robot, data = simulated_robot(_with(params, payload_kg=4.0, payload_offset_B_m=(0.1, 0.0, 0.05)))
    model = robot.model
    assert model.body_subtreemass[0] == pytest.approx(m0 + 4.0, abs=1e-9)
    assert model.body_mass.sum() == pytest.approx(base_robot.model.body_mass.sum() + 4.0, abs=1e-9)
    trunk = robot.base_body
    m_trunk = model.body_mass[trunk]
    want_com = ((m_trunk - 4.0) * com0 + 4.0 * np.array([0.1, 0.0, 0.05])) / m_trunk
    np.testing.assert_allclose(model.body_ipos[trunk], want_com, atol=1e-12)
    assert np.all(model.body_inertia[trunk] > 0)
    # The whole-robot COM that MuJoCo computes moves toward the payload.
    assert data.subtree_com[robot.base_body][0] > standing_robot(params)[1].subtree_com[robot.base_body][0]
    # The cached template is untouched: a fresh robot has the original mass.
    assert standing_robot(params)[0].model.body_subtreemass[0] == pytest.approx(m0)


def test_undisturbed_rollouts_share_one_model_and_disturbed_ones_edit_a_copy(params):
    """simulated_robot without disturbances gives the process's shared (template) model, never a
    copy it edits; with a payload it edits its own copy, and the shared model keeps its mass."""
    shared, _ = simulated_robot(params)
    assert simulated_robot(params)[0].model is shared.model
    mine, _ = standing_robot(params)
    assert mine.model is not shared.model
    m0 = shared.model.body_mass.copy()
    heavy, _ = simulated_robot(_with(params, payload_kg=2.0))
    assert heavy.model is not shared.model
    assert heavy.model.body_mass.sum() == pytest.approx(m0.sum() + 2.0, abs=1e-9)
    np.testing.assert_array_equal(shared.model.body_mass, m0)


def test_friction_in_the_model_is_what_the_params_say(params):
    robot, _ = simulated_robot(_with(params, friction_coefficient=0.35))
    model = robot.model
    np.testing.assert_array_equal(model.geom_friction[robot.foot_geom, 0], 0.35)
    assert model.geom_friction[model.geom("floor").id, 0] == 0.35
    off, _ = simulated_robot(params)
    np.testing.assert_array_equal(off.model.geom_friction, standing_robot(params)[0].model.geom_friction)


def test_push_window_gives_the_impulse_exactly(params):
    tick = params.sim.control_tick_s
    cfg = _with(params, push_impulse_Ns=12.0, push_time_s=0.5, push_duration_s=0.05,
                push_direction_deg=90.0).sim.disturbance
    push = disturbance.plan_push(cfg, seed=0, tick_s=tick, n_ticks=1000)
    assert push.start_tick == round(0.5 / tick)
    assert np.linalg.norm(push.force_W_N) * push.n_ticks * tick == pytest.approx(12.0)
    np.testing.assert_allclose(push.force_W_N / np.linalg.norm(push.force_W_N), [0.0, 1.0, 0.0], atol=1e-12)
    random = dataclasses.replace(cfg, push_random_direction=True)
    angles = {round(disturbance.push_direction_rad(random, s), 9) for s in range(5)}
    assert len(angles) == 5                                   # drawn per seed ...
    assert disturbance.push_direction_rad(random, 3) == disturbance.push_direction_rad(random, 3)  # ... repeatably


def test_a_push_changes_the_base_velocity_by_impulse_over_mass(params):
    impulse, start_s = 6.0, 0.234
    pushed = _with(params, push_impulse_Ns=impulse, push_time_s=start_s, push_duration_s=0.01,
                   push_direction_deg=90.0)
    kwargs = dict(q_diag=np.array(params_q(params)), command_xy=(0.0, 0.0), duration_s=0.468)
    a = rollout(params=params, **kwargs)
    b = rollout(params=pushed, **kwargs)
    push = disturbance.plan_push(pushed.sim.disturbance, seed=0, tick_s=params.sim.control_tick_s, n_ticks=10**6)
    mass = simulated_robot(params)[0].model.body_subtreemass[1]
    k0, k1 = push.start_tick, push.end_tick       # state at k1 is observed after the window's physics steps
    np.testing.assert_array_equal(a.state[:k0 + 1], b.state[:k0 + 1])      # nothing before the push
    dv = (b.state[k1, 9:12] - b.state[k0, 9:12]) - (a.state[k1, 9:12] - a.state[k0, 9:12])
    assert dv[1] == pytest.approx(impulse / mass, rel=0.05)     # measured: 0.975 x (the feet resist a little)
    assert abs(dv[0]) < 0.05 * impulse / mass


def params_q(params):
    from quad.config import q_from_set

    return q_from_set(params, "reference")


def test_all_off_gives_the_same_bytes(params):
    """Levels at zero switch a disturbance off whatever its other fields say: same bytes as the default."""
    kwargs = dict(q_diag=np.array(params_q(params)), command_xy=(0.3, 0.1), duration_s=0.234, seed=3)
    a = rollout(params=params, **kwargs)
    other = _with(params, payload_offset_B_m=(0.2, 0.1, 0.0), push_time_s=0.0, push_direction_deg=10.0,
                  push_random_direction=True)
    b = rollout(params=other, **kwargs)
    for field in ("state", "reference", "tau_Nm", "q", "qd", "forces_W", "base_pos_W"):
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), field
    model_a, model_b = simulated_robot(params)[0].model, standing_robot(params)[0].model
    for field in ("body_mass", "body_ipos", "body_inertia", "body_iquat", "geom_friction", "body_subtreemass"):
        assert getattr(model_a, field).tobytes() == getattr(model_b, field).tobytes(), field


def test_quad_sim_disturbance_options_are_checked_and_applied(tmp_path, capsys):
    from quad.cli import main

    assert main(["sim", "--vx", "0", "--vy", "0", "--friction", "-1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--friction" in err and "-1" in err
    argv = ["sim", "--vx", "0.3", "--vy", "0", "--duration", "0.47", "--json", "--params", str(REPO / "params.yaml")]
    assert main(argv) == 0
    plain = capsys.readouterr().out
    assert main([*argv, "--payload", "3", "--push", "10"]) == 0
    assert capsys.readouterr().out != plain
