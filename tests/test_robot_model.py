"""The robot as a parameter (quad.robot.mjcf, quad.robot.srbd): packaged robots, a user's MJCF
found by the naming convention, the SRBD figures derived from it, and one line for a model that
cannot be used."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from robot_variants import ANYMAL_LEGS, ANYMAL_PARTS, edited, menagerie_like
from tiny_config import REPO

from quad.cli_checks import on_robot
from quad.config import ConfigError, q_from_set
from quad.config.controller import RobotNamesConfig
from quad.robot.mjcf import MENAGERIE_NAMES, RobotModelError, load_robot
from quad.robot.srbd import figures, resolved
from quad.sim.rollout import rollout, standing_robot


def _with_robot(params, model: str):
    """params on another robot, its figures derived (what quad sim --robot does)."""
    return on_robot(params, model)


TWO_BOXES = """
<mujoco>
  <compiler boundmass="1e-9" boundinertia="1e-12"/>
  <worldbody>
    <body name="trunk">
      <freejoint/>
      <geom type="box" size="0.2 0.1 0.05" mass="4"/>
      <body name="tail" pos="-0.3 0 0.1" quat="0.7071067811865476 0 0 0.7071067811865476">
        <geom type="box" size="0.05 0.1 0.02" mass="1"/>
      </body>
      {legs}
    </body>
  </worldbody>
  <actuator>{motors}</actuator>
</mujoco>
"""
LEG = """
      <body name="{leg}_hip" pos="{x} {y} 0"><joint name="{leg}_hip_joint" axis="1 0 0"/>
        <body name="{leg}_thigh"><joint name="{leg}_thigh_joint" axis="0 1 0"/>
          <body name="{leg}_calf" pos="0 0 -0.2"><joint name="{leg}_calf_joint" axis="0 1 0"/>
            <geom type="sphere" size="0.02" pos="0 0 -0.2" mass="{foot_mass}"/>
          </body>
        </body>
      </body>"""


def _two_boxes(tmp_path, foot_mass: float = 0.0) -> tuple:
    """Two boxes on a free joint (trunk 4 kg, a rotated 1 kg tail) and four legs of 1e-9 kg bodies
    (MuJoCo's bound on a moving body's mass) with massless feet."""
    legs = "".join(LEG.format(leg=leg, x=x, y=y, foot_mass=foot_mass)
                   for leg, x, y in (("FL", 0.2, 0.1), ("FR", 0.2, -0.1), ("RL", -0.2, 0.1), ("RR", -0.2, -0.1)))
    motors = "".join(f'<motor joint="{leg}_{p}_joint" ctrlrange="-10 10"/>'
                     for leg in ("FL", "FR", "RL", "RR") for p in ("hip", "thigh", "calf"))
    path = tmp_path / "boxes.xml"
    path.write_text(TWO_BOXES.format(legs=legs, motors=motors))
    return path


def test_derived_mass_com_and_inertia_of_two_boxes_match_a_hand_computation(tmp_path):
    loaded = load_robot(str(_two_boxes(tmp_path)))
    f = figures(loaded, (0.0, 0.0, 0.0))
    assert f.mass_kg == pytest.approx(5.0, abs=1e-7)
    p_tail = np.array([-0.3, 0.0, 0.1])
    com = p_tail * 1.0 / 5.0
    np.testing.assert_allclose(f.com_B_m, com, atol=1e-8)

    def box(m, a, b, c):                      # half sizes: I = m/3 (b^2 + c^2), ...
        return m / 3.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])

    def shift(m, r):
        return m * (r @ r * np.eye(3) - np.outer(r, r))

    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])     # the tail, turned 90 deg about z
    expected = box(4.0, 0.2, 0.1, 0.05) + shift(4.0, -com) + Rz @ box(1.0, 0.05, 0.1, 0.02) @ Rz.T \
        + shift(1.0, p_tail - com)
    np.testing.assert_allclose(f.inertia_B_kgm2, expected, atol=1e-9)
    np.testing.assert_allclose(f.torque_limit_Nm, 10.0)
    assert f.leg_length_m == pytest.approx(0.4, abs=1e-12)
    assert any("floor" in n for n in loaded.layout.notes) and sum("site" in n for n in loaded.layout.notes) == 4


def test_derived_go2_figures_against_table_i(params):
    """The packaged Go2's whole-robot figures beside Table I's (docs/robots.md prints the comparison):
    the mass within 1 %; the inertia's yaw and pitch within 2 %; its roll 10 % below Table I's."""
    f = figures(load_robot("go2"), params.robot.stand_joint_rad)
    assert f.mass_kg == pytest.approx(15.098, rel=0.01)
    inertia = np.diag(f.inertia_B_kgm2)
    assert inertia[1] == pytest.approx(0.49, rel=0.02) and inertia[2] == pytest.approx(0.53, rel=0.02)
    assert inertia[0] == pytest.approx(0.19, rel=0.12)
    assert f.com_B_m[2] == pytest.approx(-0.021, abs=1e-3)
    np.testing.assert_allclose(f.torque_limit_Nm[0], [23.7, 23.7, 45.43])
    assert f.standing_height_m == pytest.approx(params.mpc.desired_height_m, abs=0.005)


def test_packaged_go2_needs_no_completion_and_its_layout_is_the_named_one():
    loaded = load_robot("go2")
    m, lay = loaded.model, loaded.layout
    assert lay.notes == ()
    assert m.body(lay.trunk_body).name == "base" and m.joint(lay.free_joint).name == "root"
    assert [m.geom(g).name for g in lay.foot_geom] == ["FL", "FR", "RL", "RR"]
    assert [m.site(s).name for s in lay.foot_site] == ["FL_foot", "FR_foot", "RL_foot", "RR_foot"]
    assert [m.actuator(a).name for a in lay.actuators.ravel()] == [
        f"{leg}_{p}" for leg in ("FL", "FR", "RL", "RR") for p in ("hip", "thigh", "calf")]
    assert m.geom(lay.floor_geom).name == "floor"


@pytest.fixture(scope="module")
def variant_walks(params, tmp_path_factory):
    """The reference Q at (0.5, -0.3) for 1 s: the packaged Go2 and its Menagerie-like variant."""
    path = menagerie_like(tmp_path_factory.mktemp("variant") / "go2_other_team.xml")
    q = np.array(q_from_set(params, "reference"))
    other = dataclasses.replace(params, robot=dataclasses.replace(params.robot, model=str(path)))
    return (rollout(params=params, q_diag=q, command_xy=(0.5, -0.3), duration_s=1.0),
            rollout(params=other, q_diag=q, command_xy=(0.5, -0.3), duration_s=1.0), path)


def test_a_menagerie_like_go2_walks_as_the_packaged_one(variant_walks):
    """No free joint name, no foot sites, no floor, actuators reversed, inertias in rotated frames:
    the same robot, so the same walk up to rounding (the rotated inertias are other floats)."""
    packaged, other, path = variant_walks
    notes = load_robot(str(path)).layout.notes
    assert sum("site" in n for n in notes) == 4 and any("floor" in n for n in notes)
    assert not other.fell
    np.testing.assert_allclose(other.base_pos_W, packaged.base_pos_W, atol=2e-3)
    np.testing.assert_allclose(other.tau_Nm[:50], packaged.tau_Nm[:50], atol=1e-3)


def test_position_servos_become_torque_motors_of_their_force_range(params, tmp_path):
    path = menagerie_like(tmp_path / "servos.xml", servos=True)
    loaded = load_robot(str(path))
    converted = [n for n in loaded.layout.notes if "position servo" in n]
    assert len(converted) == 12 and "[-45.43, 45.43] N m" in " ".join(converted)
    m = loaded.model
    a = loaded.layout.actuators.ravel()
    assert (m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE).all() and (m.actuator_gainprm[a, 0] == 1).all()
    robot, _ = standing_robot(dataclasses.replace(params, robot=dataclasses.replace(params.robot, model=str(path))))
    np.testing.assert_allclose(robot.torque_limit_Nm, np.tile([23.7, 23.7, 45.43], 4))


def test_other_names_are_mapped_by_robot_names(params, tmp_path):
    path = menagerie_like(tmp_path / "anymal_names.xml", anymal_names=True)
    with pytest.raises(RobotModelError, match="leg FL: no joint named 'FL_hip_joint'"):
        load_robot(str(path))
    names = RobotNamesConfig(legs=tuple(ANYMAL_LEGS.values()), parts=tuple(ANYMAL_PARTS.values()),
                             joint="{leg}_{part}_joint", foot_site="{leg}_FOOT")
    loaded = load_robot(str(path), names)
    assert [loaded.model.joint(j).name for j in loaded.layout.joints[3]] == ["RH_HAA_joint", "RH_HFE_joint",
                                                                             "RH_KFE_joint"]
    assert loaded.model.site(loaded.layout.foot_site[1]).name == "RF_FOOT"


def _rename_leg(root):
    for j in (*root.iter("joint"), *root.find("actuator")):
        for key in ("name", "joint"):
            if j.get(key) == "RL_thigh_joint":
                j.set(key, "RL_upper_joint")


def _box_foot(root):
    for g in root.iter("geom"):
        if g.get("name") == "FR":
            g.set("type", "box")
            g.set("size", "0.02 0.02 0.02")


def _no_free_joint(root):
    body = root.find("worldbody").find("body")
    body.remove(body.find("freejoint"))
    root.remove(root.find("keyframe"))


def _servo_without_range(root):
    act = root.find("actuator")
    first = act[0]
    act.remove(first)
    act.insert(0, type(first)("position", {"name": "FL_hip", "joint": "FL_hip_joint", "kp": "20",
                                             "ctrllimited": "false"}))


def _second_free_robot(root):
    world = root.find("worldbody")
    box = type(world)("body", {"name": "crate", "pos": "1 0 0.1"})
    box.append(type(world)("freejoint", {}))
    box.append(type(world)("geom", {"type": "box", "size": "0.1 0.1 0.1"}))
    world.append(box)


@pytest.mark.parametrize(("edit", "message"), [
    (_rename_leg, "leg RL: no joint named 'RL_thigh_joint'"),
    (_box_foot, "leg FR: the foot must be a sphere geom on the calf body 'FR_calf', which has box, cylinder"),
    (_no_free_joint, "no free joint: the trunk must be a floating body"),
    (_servo_without_range, "actuator 'FL_hip' on 'FL_hip_joint' has no ctrlrange or forcerange"),
    (_second_free_robot, "2 free joints (bodies ['base', 'crate'])"),
])
def test_an_unusable_model_is_one_line_naming_what_is_wrong(tmp_path, edit, message):
    path = edited(tmp_path / "bad.xml", edit)
    with pytest.raises(RobotModelError) as info:
        load_robot(str(path))
    text = str(info.value)
    assert message in text and str(path) in text and "\n" not in text


@pytest.mark.parametrize("robot", ["no_such_robot", "{tmp}/broken.xml", "{tmp}/bad.xml"])
def test_quad_sim_robot_option_refuses_an_unusable_model_in_one_line(tmp_path, robot):
    (tmp_path / "broken.xml").write_text("<mujoco><worldbody><body>")
    edited(tmp_path / "bad.xml", _box_foot)
    robot = robot.format(tmp=tmp_path)
    done = subprocess.run([sys.executable, "-m", "quad.cli_entry", "sim", "--robot", robot, "--vx", "0.3", "--vy", "0",
                           "--duration", "0.5", "--params", str(REPO / "params.yaml")],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quad sim: error: --robot: robot.model: "), done.stderr
    assert "Traceback" not in done.stderr


def test_a_figure_in_params_overrides_the_derived_one(params):
    a1 = _with_robot(params, "a1")
    assert a1.robot.mass_kg == pytest.approx(12.453, abs=1e-3)
    assert a1.mpc.desired_height_m == pytest.approx(0.249, abs=2e-3)
    given = resolved(dataclasses.replace(a1, robot=dataclasses.replace(a1.robot, mass_kg=13.0)))
    assert given.robot.mass_kg == 13.0 and given.robot.com_B_m == a1.robot.com_B_m


def test_params_null_figures_are_derived_and_a_bad_model_names_the_field(tmp_path):
    import yaml

    from quad.config import load_params

    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    raw["robot"].update(model="a1", mass_kg=None, com_B_m=None, inertia_B_kgm2=None)
    raw["mpc"]["desired_height_m"] = None
    (tmp_path / "a1.yaml").write_text(yaml.safe_dump(raw))
    p = load_params(tmp_path / "a1.yaml")
    assert p.robot.inertia_B_kgm2 == pytest.approx((0.1411, 0.3672, 0.3996), abs=1e-4)
    raw["robot"]["model"] = str(tmp_path / "missing.xml")
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match=r"bad.yaml: robot.model: '.* is neither a packaged robot"):
        load_params(tmp_path / "bad.yaml")


@pytest.fixture(scope="module")
def a1_walk(params):
    a1 = _with_robot(params, "a1")
    q = np.array(q_from_set(a1, "reference"))
    return a1, rollout(params=a1, q_diag=q, command_xy=(0.5, -0.3), duration_s=1.0)


def test_a1_swing_feet_carry_no_force_and_the_cone_holds(a1_walk):
    a1, walk = a1_walk
    assert not walk.fell
    swing = ~walk.contact
    assert swing.any() and np.all(walk.forces_W[swing] == 0.0)
    f = walk.forces_W[walk.contact]
    mu = a1.mpc.friction_coefficient
    assert np.all(np.abs(f[:, 0]) <= mu * f[:, 2]) and np.all(np.abs(f[:, 1]) <= mu * f[:, 2])
    assert np.all(f[:, 2] <= a1.mpc.force_z_max_N)


def test_a1_torques_within_its_limits_and_it_stands_at_its_height(a1_walk):
    a1, walk = a1_walk
    robot, _ = standing_robot(a1)
    np.testing.assert_allclose(robot.torque_limit_Nm, 33.5)
    assert np.all(np.abs(walk.tau_Nm) <= 33.5 + 1e-12)
    assert walk.state[0, 5] == pytest.approx(a1.mpc.desired_height_m, abs=2e-3)
    assert abs(walk.state[-200:, 5].mean() - a1.mpc.desired_height_m) < 0.03


def test_a_quad_sim_log_records_its_robot_and_quad_view_draws_it(tmp_path):
    """quad sim --robot a1 --mcap: the log's metadata names the robot, and quad view --rrd rebuilds that robot."""
    from quad.recording.mcap_log import list_rollouts

    run = [sys.executable, "-m", "quad.cli_entry"]
    done = subprocess.run([*run, "sim", "--robot", "a1", "--vx", "0.3", "--vy", "0", "--duration", "0.5", "--params",
                           str(REPO / "params.yaml"), "--mcap", str(tmp_path / "a1.mcap")],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    meta = list_rollouts(tmp_path / "a1.mcap")[0]
    assert meta["robot"] == "a1" and meta["robot_names"]["legs"] == ["FL", "FR", "RL", "RR"]
    from quad.recording.robot_meta import logged_robot

    assert logged_robot(meta) == ("a1", MENAGERIE_NAMES)                  # what quad view draws
    with pytest.raises(ConfigError, match=r"robot\.model: 'gone\.xml' is neither"):
        logged_robot({**meta, "robot": "gone.xml"})
    shown = subprocess.run([*run, "view", str(tmp_path / "a1.mcap"), "--rrd", str(tmp_path / "a1.rrd")],
                           capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert shown.returncode == 0, shown.stderr
    assert (tmp_path / "a1.rrd").stat().st_size > 0


def test_a_collection_shard_records_a_robot_other_than_the_go2_and_quad_view_draws_it(params, tmp_path):
    """simulate_shard (every collection's worker): an A1 shard names its robot, so `quad view` draws the
    A1; a Go2 shard under the default names records no robot key (its bytes are those of before)."""
    from quad.recording.mcap_log import list_rollouts
    from quad.recording.robot_meta import logged_robot
    from quad.store.rollout_jobs import RolloutJob, ShardTask, simulate_shard

    job = RolloutJob(0, (30.0,) * 12, 0.3, 0.0, 5, 0.1)
    metas = {}
    for name, run_params in (("go2", params), ("a1", _with_robot(params, "a1"))):
        (tmp_path / f"{name}.mcap").write_bytes(simulate_shard(ShardTask("s.mcap", (job,), run_params, "fp")).mcap)
        metas[name] = list_rollouts(tmp_path / f"{name}.mcap")[0]
    assert "robot" not in metas["go2"] and "robot_names" not in metas["go2"]
    assert logged_robot(metas["go2"]) == ("go2", MENAGERIE_NAMES)
    assert metas["a1"]["robot"] == "a1" and logged_robot(metas["a1"]) == ("a1", MENAGERIE_NAMES)
    shown = subprocess.run([sys.executable, "-m", "quad.cli_entry", "view", str(tmp_path / "a1.mcap"), "--rrd",
                            str(tmp_path / "a1.rrd")], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert shown.returncode == 0 and "(rollout 0 of" in shown.stdout, shown.stderr
