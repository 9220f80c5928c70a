"""Bounds on what a robot file yields, checked once where the robot is resolved (quad.robot.srbd).

A figure written by hand in params.yaml has bounds (quad.config.controller: robot.mass_kg in
[1, 200] kg, ...); the same figure derived from an MJCF gets the same ones, whether params.yaml
overrides it or not, because the simulated robot is the file's: a trunk of 1e9 kg would walk (and
fall) under any MPC model. Bounds of figures no hand-written param has:

- leg_length_m (hip joint to knee plus knee to foot centre): [0.05, 1.5] m, legs of a robot
  whose standing height lies in mpc.desired_height_m's [0.1, 0.6] m;
- torque_limit_Nm: every actuator's range finite, its upper end in (0, 2000] N m;
- joint limits: a limited leg joint's range is finite, with its lower end below its upper, and
  holds the standing pose (robot.stand_joint_rad), which the feet are placed from.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quad.config import LEG_NAMES
from quad.config.controller import MpcConfig, RobotConfig
from quad.robot.mjcf import LoadedRobot, RobotModelError

LEG_LENGTH_M = (0.05, 1.5)
TORQUE_LIMIT_NM = (0.0, 2000.0)
"""An actuator's upper torque: above the first (exclusive), at most the second."""
_PARTS = ("hip", "thigh", "calf")


def _range(config: type, name: str) -> tuple[float, float]:
    meta = next(f.metadata for f in dataclasses.fields(config) if f.name == name)
    return float(meta["lo"]), float(meta["hi"])


def _out(value: float, lo: float, hi: float) -> bool:
    return not (np.isfinite(value) and lo <= value <= hi)


def check_figures(loaded: LoadedRobot, figures, stand_joint_rad: tuple[float, ...]) -> None:
    """Raise RobotModelError (one line naming robot.model's file and the figure) where a figure of
    the file (quad.robot.srbd.SrbdFigures) is out of its bounds (module docstring)."""
    where = f"robot.model: {loaded.source}"
    lo, hi = _range(RobotConfig, "mass_kg")
    if _out(figures.mass_kg, lo, hi):
        raise RobotModelError(f"{where}: the robot's mass is {figures.mass_kg:.6g} kg, outside robot.mass_kg's "
                              f"range [{lo:g}, {hi:g}] kg")
    lo, hi = _range(RobotConfig, "com_B_m")
    for axis, v in zip("xyz", figures.com_B_m, strict=True):
        if _out(float(v), lo, hi):
            raise RobotModelError(f"{where}: the COM's {axis} in the trunk frame is {v:.6g} m, outside "
                                  f"robot.com_B_m's range [{lo:g}, {hi:g}] m")
    lo, hi = _range(RobotConfig, "inertia_B_kgm2")
    for axis, v in zip("xyz", np.diag(figures.inertia_B_kgm2), strict=True):
        if _out(float(v), lo, hi):
            raise RobotModelError(f"{where}: the composite inertia's {axis}{axis} is {v:.6g} kg m^2, outside "
                                  f"robot.inertia_B_kgm2's range [{lo:g}, {hi:g}] kg m^2")
    lo, hi = LEG_LENGTH_M
    if _out(figures.leg_length_m, lo, hi):
        raise RobotModelError(f"{where}: the leg is {figures.leg_length_m:.6g} m long (hip to knee to foot), "
                              f"outside [{lo:g}, {hi:g}] m")
    lo, hi = _range(MpcConfig, "desired_height_m")
    if _out(figures.standing_height_m, lo, hi):
        raise RobotModelError(f"{where}: it stands {figures.standing_height_m:.6g} m high at robot.stand_joint_rad, "
                              f"outside mpc.desired_height_m's range [{lo:g}, {hi:g}] m")
    _check_actuators_and_joints(loaded, figures.torque_limit_Nm, stand_joint_rad, where)


def _check_actuators_and_joints(loaded: LoadedRobot, torque_limit_Nm: np.ndarray,
                                stand_joint_rad: tuple[float, ...], where: str) -> None:
    model, lay = loaded.model, loaded.layout
    lo, hi = TORQUE_LIMIT_NM
    for leg in range(4):
        for part in range(3):
            joint = model.joint(int(lay.joints[leg, part])).name
            top = float(torque_limit_Nm[leg, part])
            if not np.isfinite(top) or not lo < top <= hi:
                raise RobotModelError(f"{where}: joint {joint!r}: its actuator's torque limit is {top:.6g} N m, "
                                      f"outside ({lo:g}, {hi:g}] N m")
            j = int(lay.joints[leg, part])
            if not model.jnt_limited[j]:
                continue
            low, high = (float(v) for v in model.jnt_range[j])
            if not (np.isfinite(low) and np.isfinite(high) and low < high):
                raise RobotModelError(f"{where}: joint {joint!r}: range [{low:g}, {high:g}] rad is not an interval")
            stand = float(stand_joint_rad[part])
            if not low <= stand <= high:
                raise RobotModelError(f"{where}: leg {LEG_NAMES[leg]}: robot.stand_joint_rad's {_PARTS[part]} "
                                      f"{stand:g} rad is outside joint {joint!r}'s range [{low:g}, {high:g}] rad")
