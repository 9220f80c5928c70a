"""Bounds on the figures a robot file yields (quad.robot.bounds): the ranges of the hand-written
params (robot.mass_kg, robot.inertia_B_kgm2, ...), checked where the robot is resolved, whether
params.yaml overrides the figure or not (the simulated robot is the file's)."""

from __future__ import annotations

import dataclasses
import hashlib
import math
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from quad.robot.mjcf import RobotModelError
from quad.robot.srbd import resolved

ROBOT = """
<mujoco>
  <compiler angle="radian" boundmass="1e-9" boundinertia="1e-12"/>
  <worldbody>
    <body name="trunk">
      <freejoint/>
      <inertial pos="0 0 0" mass="{mass}" diaginertia="{inertia} {inertia} {inertia}"/>
      <geom type="box" size="0.2 0.1 0.05" contype="0" conaffinity="0" mass="0"/>
      {legs}
    </body>
  </worldbody>
  <actuator>{motors}</actuator>
</mujoco>
"""
LEG = """
      <body name="{leg}_hip" pos="{x} {y} 0"><joint name="{leg}_hip_joint" axis="1 0 0"/>
        <body name="{leg}_thigh"><joint name="{leg}_thigh_joint" axis="0 1 0" {thigh_range}/>
          <body name="{leg}_calf" pos="0 0 -{half}"><joint name="{leg}_calf_joint" axis="0 1 0"/>
            <geom type="sphere" size="0.02" pos="0 0 -{half}" mass="0"/>
          </body>
        </body>
      </body>"""


def robot_file(folder: Path, *, mass: float = 10.0, inertia: float = 0.1, half_leg: float = 0.2,
               torque: float = 10.0, thigh_range: str = "") -> str:
    """A trunk of ``mass`` kg and isotropic ``inertia`` (kg m^2) on four legs of 2 x ``half_leg`` m
    whose bodies weigh 1e-9 kg (so the whole robot's figures are the trunk's), each joint driven by
    a motor of +-``torque`` N m; its path, named by its content (the robot loader caches by path)."""
    legs = "".join(LEG.format(leg=leg, x=x, y=y, half=half_leg, thigh_range=thigh_range)
                   for leg, x, y in (("FL", 0.2, 0.1), ("FR", 0.2, -0.1), ("RL", -0.2, 0.1), ("RR", -0.2, -0.1)))
    motors = "".join(f'<motor joint="{leg}_{p}_joint" ctrlrange="{-torque:.17g} {torque:.17g}"/>'
                     for leg in ("FL", "FR", "RL", "RR") for p in ("hip", "thigh", "calf"))
    text = ROBOT.format(mass=f"{mass:.17g}", inertia=f"{inertia:.17g}", legs=legs, motors=motors)
    path = folder / f"robot-{hashlib.sha256(text.encode()).hexdigest()[:16]}.xml"
    path.write_text(text)
    return str(path)


def _on(params, model: str):
    """params on the file's robot, its figures derived (null)."""
    robot = dataclasses.replace(params.robot, model=model, stand_joint_rad=(0.0, 0.0, 0.0), mass_kg=None,
                                com_B_m=None, inertia_B_kgm2=None)
    return dataclasses.replace(params, robot=robot, mpc=dataclasses.replace(params.mpc, desired_height_m=None))


def _off(value: float, lo: float, hi: float) -> bool:
    """Clearly inside or clearly outside [lo, hi] (the derived figures carry rounding)."""
    return min(abs(math.log(value / lo)), abs(math.log(value / hi))) > 1e-6


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mass=st.floats(1e-2, 1e6).filter(lambda m: _off(m, 1.0, 200.0)))
def test_the_robot_mass_has_robot_mass_kgs_range_whether_overridden_or_not(params, mass):
    inertia = min(max(0.1, mass * 1e-3), 5.0)                  # a plausible inertia, within its own bounds
    with tempfile.TemporaryDirectory() as folder:
        model = robot_file(Path(folder), mass=mass, inertia=inertia)
        for given_mass in (None, 15.0):                        # derived, or Table I's written over it
            p = _on(params, model)
            p = dataclasses.replace(p, robot=dataclasses.replace(p.robot, mass_kg=given_mass))
            if 1.0 <= mass <= 200.0:
                assert resolved(p).robot.mass_kg == pytest.approx(given_mass or mass, rel=1e-6)
            else:
                with pytest.raises(RobotModelError, match=rf"^robot.model: {folder}/robot-\w+\.xml: the robot's mass "
                                                          r"is \S+ kg, outside robot.mass_kg's range \[1, 200\] kg$"):
                    resolved(p)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(inertia=st.floats(1e-7, 1e3).filter(lambda i: _off(i, 1e-4, 10.0)))
def test_the_composite_inertia_has_robot_inertias_range(params, inertia):
    with tempfile.TemporaryDirectory() as folder:
        p = _on(params, robot_file(Path(folder), inertia=inertia))
        if 1e-4 <= inertia <= 10.0:
            assert resolved(p).robot.inertia_B_kgm2 == pytest.approx((inertia,) * 3, rel=1e-6)
        else:
            with pytest.raises(RobotModelError, match=r"the composite inertia's xx is \S+ kg m\^2, outside "
                                                      r"robot.inertia_B_kgm2's range \[0.0001, 10\] kg m\^2$"):
                resolved(p)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(half_leg=st.floats(0.005, 2.0))
def test_leg_length_and_standing_height_are_bounded(params, half_leg):
    """Legs of 2 x half_leg: a leg outside [0.05, 1.5] m, or a standing height outside
    mpc.desired_height_m's [0.1, 0.6] m, is refused naming which."""
    with tempfile.TemporaryDirectory() as folder:
        p = _on(params, robot_file(Path(folder), half_leg=half_leg))
        leg, height = 2 * half_leg, 2 * half_leg + 0.02            # the foot sphere's radius below
        assume(_off(leg, 0.05, 1.5) and _off(height, 0.1, 0.6))
        if not 0.05 <= leg <= 1.5:
            with pytest.raises(RobotModelError, match=r"the leg is \S+ m long \(hip to knee to foot\), outside"):
                resolved(p)
        elif not 0.1 <= height <= 0.6:
            with pytest.raises(RobotModelError, match=r"it stands \S+ m high at robot.stand_joint_rad, outside "
                                                      r"mpc.desired_height_m's range \[0.1, 0.6\] m"):
                resolved(p)
        else:
            assert resolved(p).mpc.desired_height_m == pytest.approx(height, abs=1e-9)


def test_a_torque_limit_and_a_stand_pose_outside_a_joint_range_are_refused(params, tmp_path):
    with pytest.raises(RobotModelError, match=r"joint 'FL_hip_joint': its actuator's torque limit is 100000 N m, "
                                              r"outside \(0, 2000\] N m$"):
        resolved(_on(params, robot_file(tmp_path, torque=1e5)))
    with pytest.raises(RobotModelError, match=r"leg FL: robot.stand_joint_rad's thigh 0 rad is outside joint "
                                              r"'FL_thigh_joint''s range \[0.5, 1.5\] rad$"):
        resolved(_on(params, robot_file(tmp_path, thigh_range='range="0.5 1.5"')))
    assert resolved(_on(params, robot_file(tmp_path, thigh_range='range="-0.5 1.5"'))).robot.mass_kg == \
        pytest.approx(10.0)


def test_the_packaged_robots_are_within_every_bound(params):
    from quad.cli_checks import on_robot

    assert resolved(params).robot.mass_kg == params.robot.mass_kg
    assert on_robot(params, "a1").robot.mass_kg == pytest.approx(12.453, abs=1e-3)
