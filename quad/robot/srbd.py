"""The single-rigid-body figures of a robot, computed from its MJCF, and the params they complete.

At the standing pose (trunk level at the origin, every leg at robot.stand_joint_rad):

- mass_kg: every body's mass;
- com_B_m (3,): the whole robot's centre of mass in the trunk frame;
- inertia_B_kgm2 (3, 3): the composite inertia about that centre, trunk axes (each body's inertia
  in its own inertial frame, rotated, plus the parallel-axis term); the MPC takes its diagonal;
- hip_B_m (4, 3): the thigh joints' centres in the trunk frame (where a foot stands under);
- leg_length_m: hip joint to knee plus knee to foot centre (FL);
- standing_height_m: the COM's height with the feet on the floor at that pose;
- torque_limit_Nm (4, 3): the actuators' ranges (hip, thigh, calf).

:func:`resolved` checks them (quad.robot.bounds) and fills the params left null (robot.mass_kg, com_B_m, inertia_B_kgm2,
mpc.desired_height_m) with these figures; a number in params.yaml overrides its figure (the Go2
study keeps Table I's). :func:`figures_table` prints derived beside used (docs/robots.md).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from quad.config import LEG_NAMES, Params
from quad.robot.bounds import check_figures
from quad.robot.mjcf import LoadedRobot, load_robot


@dataclasses.dataclass(frozen=True)
class SrbdFigures:
    """Module docstring: mass_kg, com_B_m (3,), inertia_B_kgm2 (3, 3), hip_B_m (4, 3), leg_length_m,
    standing_height_m, torque_limit_Nm (4, 3)."""

    mass_kg: float
    com_B_m: np.ndarray
    inertia_B_kgm2: np.ndarray
    hip_B_m: np.ndarray
    leg_length_m: float
    standing_height_m: float
    torque_limit_Nm: np.ndarray


def standing_data(loaded: LoadedRobot, stand_joint_rad: tuple[float, ...]) -> mujoco.MjData:
    """MjData of the model with the trunk level at the origin and each leg at stand_joint_rad, after mj_kinematics."""
    model, lay = loaded.model, loaded.layout
    data = mujoco.MjData(model)
    qp = int(model.jnt_qposadr[lay.free_joint])
    data.qpos[qp:qp + 7] = [0, 0, 0, 1, 0, 0, 0]
    data.qpos[model.jnt_qposadr[lay.joints].ravel()] = np.tile(np.asarray(stand_joint_rad, dtype=float), 4)
    mujoco.mj_kinematics(model, data)
    return data


def composite_inertia(model: mujoco.MjModel, data: mujoco.MjData, bodies: np.ndarray,
                      about_W: np.ndarray) -> np.ndarray:
    """Inertia (3, 3), world axes, of ``bodies`` about the point about_W (3,) (after mj_kinematics)."""
    total = np.zeros((3, 3))
    for b in bodies:
        R = data.ximat[b].reshape(3, 3)
        r = data.xipos[b] - about_W
        m = float(model.body_mass[b])
        total += R @ np.diag(model.body_inertia[b]) @ R.T + m * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return total


def figures(loaded: LoadedRobot, stand_joint_rad: tuple[float, ...]) -> SrbdFigures:
    """The robot's figures at its standing pose (module docstring)."""
    model, lay = loaded.model, loaded.layout
    data = standing_data(loaded, stand_joint_rad)
    bodies = np.arange(1, model.nbody)
    masses = model.body_mass[bodies]
    mass = float(masses.sum())
    com_W = (masses[:, None] * data.xipos[bodies]).sum(axis=0) / mass
    R_WB = data.xmat[lay.trunk_body].reshape(3, 3)
    p_WB = data.xpos[lay.trunk_body]
    inertia_W = composite_inertia(model, data, bodies, com_W)
    hips_W = data.xanchor[lay.joints[:, 1]]
    knee_W, foot_W = data.xanchor[lay.joints[0, 2]], data.geom_xpos[lay.foot_geom[0]]
    lowest = min(float(data.geom_xpos[g][2]) for g in lay.foot_geom)
    radius = float(model.geom_size[lay.foot_geom[0], 0])
    limits = model.actuator_ctrlrange[lay.actuators.ravel(), 1].reshape(4, 3)
    return SrbdFigures(
        mass_kg=mass, com_B_m=R_WB.T @ (com_W - p_WB), inertia_B_kgm2=R_WB.T @ inertia_W @ R_WB,
        hip_B_m=(hips_W - p_WB) @ R_WB, leg_length_m=float(np.linalg.norm(knee_W - hips_W[0])
                                                           + np.linalg.norm(foot_W - knee_W)),
        standing_height_m=float(com_W[2] - (lowest - radius)), torque_limit_Nm=limits.copy())


def robot_figures(params: Params) -> SrbdFigures:
    """The figures of params.robot.model (loaded with robot.names) at robot.stand_joint_rad."""
    return figures(load_robot(params.robot.model, params.robot.names), params.robot.stand_joint_rad)


def resolved(params: Params) -> Params:
    """params with robot.mass_kg, com_B_m, inertia_B_kgm2 and mpc.desired_height_m filled from the
    robot's figures where null (the robot is loaded, and so checked, either way: its figures within
    the bounds of quad.robot.bounds)."""
    loaded = load_robot(params.robot.model, params.robot.names)
    f = figures(loaded, params.robot.stand_joint_rad)
    check_figures(loaded, f, params.robot.stand_joint_rad)
    r, mpc = params.robot, params.mpc
    robot = dataclasses.replace(
        r, mass_kg=f.mass_kg if r.mass_kg is None else r.mass_kg,
        com_B_m=tuple(float(v) for v in f.com_B_m) if r.com_B_m is None else r.com_B_m,
        inertia_B_kgm2=tuple(float(v) for v in np.diag(f.inertia_B_kgm2)) if r.inertia_B_kgm2 is None
        else r.inertia_B_kgm2)
    height = f.standing_height_m if mpc.desired_height_m is None else mpc.desired_height_m
    return dataclasses.replace(params, robot=robot, mpc=dataclasses.replace(mpc, desired_height_m=height))


def _figure(name: str, v: float) -> str:
    return f"{round(v, 4) + 0.0:.4f}" if name == "com_B_m" else f"{v:.4g}"      # + 0.0: no "-0.0000"


def figures_table(params: Params, raw_robot: dict) -> str:
    """Markdown: each SRBD figure derived from the MJCF beside the one params.yaml gives (raw_robot:
    the file's robot section, null where derived), and their difference."""
    f = robot_figures(params)
    rows = [("mass_kg", [f.mass_kg], raw_robot.get("mass_kg")),
            ("com_B_m", list(f.com_B_m), raw_robot.get("com_B_m")),
            ("inertia_B_kgm2 (diagonal)", list(np.diag(f.inertia_B_kgm2)), raw_robot.get("inertia_B_kgm2"))]
    lines = ["| figure | derived from the MJCF | params.yaml | params.yaml - derived |", "|---|---|---|---|"]
    for name, derived, given in rows:
        shown = ", ".join(_figure(name, v) for v in derived)
        if given is None:
            lines.append(f"| {name} | {shown} | (derived) | 0 |")
            continue
        given = [given] if isinstance(given, (int, float)) else list(given)
        if name == "com_B_m":                    # a position near 0: the difference in mm, not in percent
            diff = ", ".join(f"{1000 * (g - d):+.1f} mm" for g, d in zip(given, derived, strict=True))
        else:
            diff = ", ".join(f"{100 * (g - d) / d:+.1f} %" for g, d in zip(given, derived, strict=True))
        lines.append(f"| {name} | {shown} | {', '.join(_figure(name, g) for g in given)} | {diff} |")
    off = f.inertia_B_kgm2[np.triu_indices(3, 1)]
    lines.append(f"| inertia off-diagonal (xy, xz, yz) | {', '.join(f'{v:.4g}' for v in off)} | (not modelled) | |")
    hips = "; ".join(f"{leg} ({', '.join(f'{v:.4f}' for v in h)})" for leg, h in zip(LEG_NAMES, f.hip_B_m, strict=True))
    lines.append(f"| hip_B_m | {hips} | (from the model) | |")
    lines.append(f"| leg_length_m | {f.leg_length_m:.4f} | (from the model) | |")
    lines.append(f"| standing_height_m (COM) | {f.standing_height_m:.4f} | mpc.desired_height_m "
                 f"{params.mpc.desired_height_m:.4g} | |")
    lim = ", ".join(f"{v:g}" for v in f.torque_limit_Nm[0])
    lines.append(f"| torque_limit_Nm (hip, thigh, calf) | {lim} | (from the model) | |")
    return "\n".join(lines)
