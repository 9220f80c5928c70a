"""Any quadruped MJCF made usable by the controller: found by a naming convention, checked, completed.

The source is a packaged robot's name (``go2``, ``a1``: quad/robot/<name>.xml) or the path of an
MJCF file. What the controller needs is found as follows (robot.names maps other conventions; the
defaults are Unitree's and MuJoCo Menagerie's):

- the trunk: the body of the one free joint (its name does not matter, nor whether it has one);
- the leg joints: hinges named ``names.joint.format(leg=L, part=P)`` for L in ``names.legs``
  (front-left, front-right, rear-left, rear-right) and P in ``names.parts`` (abduction, hip,
  knee), each in the subtree of the one before (the trunk, the hip, the thigh);
- the foot: the sphere geom of the calf (or of a body welded to it) farthest from the knee; a
  site ``names.foot_site.format(leg=L)`` at its centre is added when there is none;
- the actuators: the one actuator on each leg joint. Torque motors are used as they are (a gear
  other than 1 is folded into the ctrlrange: the same torques). A position servo with a force
  range is converted to a torque motor with that range (the loader says so: the controller
  computes torques, a servo's own PD law would fight it); one without a force range is refused
  (its torque limit is unknown), as is any other kind (velocity, muscle, ...);
- the floor: a plane geom of the world body; a plane is added when there is none (a robot
  description without a scene).

Anything else that makes the model unusable (no free joint, a missing or non-hinge leg joint, a
foot that is not a sphere, no actuator or two on a joint, a joint without a torque limit) raises
:class:`RobotModelError`: one line that names the file and what is missing or wrong. Everything
else in the file (its bodies' inertias in any frame, contact parameters, solver options, extra
geoms) is left as it is; the physics timestep is set by the caller.
"""

from __future__ import annotations

import dataclasses
import functools
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from quad.config import LEG_NAMES, ConfigError
from quad.config.controller import PACKAGED_ROBOTS, RobotNamesConfig
from quad.config.fields import short
from quad.robot.files import RobotFiles, robot_files

PACKAGED = PACKAGED_ROBOTS
"""The robots shipped with quad (quad/robot/<name>.xml): quad.config.controller.PACKAGED_ROBOTS."""


class RobotModelError(ConfigError):
    """An MJCF the controller cannot use: the message names the file and what is wrong."""


MENAGERIE_NAMES = RobotNamesConfig(legs=LEG_NAMES, parts=("hip", "thigh", "calf"), joint="{leg}_{part}_joint",
                                   foot_site="{leg}_foot")
"""The default convention (params.yaml's robot.names): Unitree's and MuJoCo Menagerie's."""


def joint_name(names: RobotNamesConfig, leg: int, part: int) -> str:
    """The file's name of a leg joint (leg in LEG_NAMES order; part 0, 1, 2: abduction, hip, knee)."""
    return names.joint.format(leg=names.legs[leg], part=names.parts[part])


def site_name(names: RobotNamesConfig, leg: int) -> str:
    return names.foot_site.format(leg=names.legs[leg])


@dataclasses.dataclass(frozen=True)
class RobotLayout:
    """Ids into the compiled model, legs in LEG_NAMES order, joints hip, thigh, calf.

    trunk_body, free_joint, floor_geom: int; joints, actuators: (4, 3) int; foot_geom, foot_site,
    thigh_body: (4,) int; notes: what the loader changed in the file, one sentence each."""

    trunk_body: int
    free_joint: int
    floor_geom: int
    joints: np.ndarray
    actuators: np.ndarray
    foot_geom: np.ndarray
    foot_site: np.ndarray
    thigh_body: np.ndarray
    notes: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class LoadedRobot:
    """A compiled model (never edited: callers copy it) and its layout; source: the main file;
    files: every file it is made of (quad.robot.files); digest: theirs, which enters the rollouts'
    fingerprint and every log's metadata."""

    model: mujoco.MjModel
    layout: RobotLayout
    source: Path
    digest: str
    files: RobotFiles


def mjcf_source(model: str) -> Path:
    """The file of robot.model: a packaged robot's MJCF, or the path given (which must exist)."""
    if model in PACKAGED:
        return Path(str(resources.files("quad.robot") / f"{model}.xml"))
    path = Path(model)
    if not path.is_file():
        raise RobotModelError(f"robot.model: {short(model)} is neither a packaged robot ({', '.join(PACKAGED)}) "
                              "nor an MJCF file")
    return path


@functools.lru_cache(maxsize=8)
def load_robot(model: str, names: RobotNamesConfig = MENAGERIE_NAMES) -> LoadedRobot:
    """robot.model (a packaged name or an MJCF path) compiled and completed (module docstring)."""
    path = mjcf_source(model)
    files = robot_files(path)            # every file MuJoCo will open, checked and bounded before it does
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        compiled = spec.compile()
    except Exception as exc:                       # MuJoCo's parse and compile errors: their first line
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise RobotModelError(f"robot.model: {path}: MuJoCo cannot load it: {first}") from None
    notes = _complete(spec, compiled, names, path)
    if notes:
        compiled = spec.compile()
    layout = _find(compiled, names, path, notes=tuple(notes))
    return LoadedRobot(model=compiled, layout=layout, source=path, digest=files.digest, files=files)


def _name(model: mujoco.MjModel, kind: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(model, kind, i) or f"#{i}"


def _fail(path: Path, what: str) -> RobotModelError:
    return RobotModelError(f"robot.model: {path}: {what}")


def _subtree(model: mujoco.MjModel, root: int, body: int) -> bool:
    while body > 0 and body != root:
        body = int(model.body_parentid[body])
    return body == root


def _free_joint(model: mujoco.MjModel, path: Path) -> int:
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    if not free:
        raise _fail(path, "no free joint: the trunk must be a floating body (<freejoint/>)")
    if len(free) > 1:
        bodies = [_name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.jnt_bodyid[j])) for j in free]
        raise _fail(path, f"{len(free)} free joints (bodies {short(bodies)}): one robot, one floating trunk")
    return free[0]


def _leg_joints(model: mujoco.MjModel, names: RobotNamesConfig, path: Path, trunk: int) -> np.ndarray:
    joints = np.empty((4, 3), dtype=np.int64)
    for leg in range(4):
        parent = trunk
        for part in range(3):
            name = joint_name(names, leg, part)
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise _fail(path, f"leg {LEG_NAMES[leg]}: no joint named {name!r} (robot.names.joint "
                                  f"{names.joint!r}, legs {list(names.legs)}, parts {list(names.parts)})")
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise _fail(path, f"leg {LEG_NAMES[leg]}: joint {name!r} is not a hinge")
            body = int(model.jnt_bodyid[j])
            if body == parent or not _subtree(model, parent, body):
                raise _fail(path, f"leg {LEG_NAMES[leg]}: joint {name!r} is not below the "
                                  f"{'trunk' if part == 0 else repr(joint_name(names, leg, part - 1))}")
            joints[leg, part], parent = j, body
    return joints


def _welded(model: mujoco.MjModel, body: int) -> list[int]:
    """body and the bodies below it that move with it (no joint between)."""
    out = [body]
    for b in range(body + 1, model.nbody):
        if int(model.body_parentid[b]) in out and model.body_jntnum[b] == 0:
            out.append(b)
    return out


def _foot_geom(model: mujoco.MjModel, calf_joint: int, leg: int, path: Path) -> int:
    calf = int(model.jnt_bodyid[calf_joint])
    bodies = _welded(model, calf)
    geoms = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies]
    spheres = [g for g in geoms if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE]
    if not spheres:
        kinds = sorted({mujoco.mjtGeom(int(model.geom_type[g])).name.removeprefix("mjGEOM_").lower() for g in geoms})
        raise _fail(path, f"leg {LEG_NAMES[leg]}: the foot must be a sphere geom on the calf body "
                          f"{_name(model, mujoco.mjtObj.mjOBJ_BODY, calf)!r}, which has "
                          f"{', '.join(kinds) if kinds else 'no geom'}")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    knee = data.xanchor[calf_joint]
    return max(spheres, key=lambda g: (float(np.linalg.norm(data.geom_xpos[g] - knee)), -g))


def _actuator(model: mujoco.MjModel, joint: int, path: Path) -> int:
    name = _name(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    on = [a for a in range(model.nu) if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
          and int(model.actuator_trnid[a, 0]) == joint]
    if len(on) != 1:
        raise _fail(path, f"joint {name!r}: {'no actuator' if not on else f'{len(on)} actuators'} "
                          "(one torque motor per leg joint)")
    return on[0]


def _kind(model: mujoco.MjModel, a: int) -> str:
    """motor | servo (position) | other."""
    if (model.actuator_dyntype[a] != mujoco.mjtDyn.mjDYN_NONE
            or model.actuator_gaintype[a] != mujoco.mjtGain.mjGAIN_FIXED):
        return "other"
    if model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE:
        return "motor"
    kp, bias = model.actuator_gainprm[a, 0], model.actuator_biasprm[a]
    if model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE and bias[0] == 0 and bias[1] == -kp:
        return "servo"
    return "other"


def _torque_range(model: mujoco.MjModel, a: int, kind: str) -> tuple[float, float] | None:
    """The actuator's torque range (N m) at the joint, None if unlimited: a motor's ctrlrange x gear
    (within its forcerange); a servo's forcerange (its ctrlrange is one of joint positions)."""
    lo_hi = None
    if kind == "motor" and model.actuator_ctrllimited[a]:
        gear = float(model.actuator_gear[a, 0])
        lo, hi = sorted(float(v) * gear for v in model.actuator_ctrlrange[a])
        lo_hi = (lo, hi)
    if model.actuator_forcelimited[a]:
        flo, fhi = (float(v) for v in model.actuator_forcerange[a])
        lo_hi = (flo, fhi) if lo_hi is None else (max(lo_hi[0], flo), min(lo_hi[1], fhi))
    return lo_hi


def _floor(model: mujoco.MjModel) -> int | None:
    planes = [g for g in range(model.ngeom)
              if model.geom_bodyid[g] == 0 and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    return planes[0] if planes else None


def _complete(spec: mujoco.MjSpec, model: mujoco.MjModel, names: RobotNamesConfig, path: Path) -> list[str]:
    """Edit ``spec`` (compiled as ``model``) so that :func:`_find` needs nothing more: foot sites,
    a floor, torque motors. Returns one note per change (none for a file that needs none)."""
    free = _free_joint(model, path)
    joints = _leg_joints(model, names, path, int(model.jnt_bodyid[free]))
    bodies = {b.id: b for b in spec.bodies}            # ids of the compile above: taken before any edit
    actuators = {a.id: a for a in spec.actuators}
    notes = []
    for leg in range(4):
        site = site_name(names, leg)
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site) < 0:
            g = _foot_geom(model, int(joints[leg, 2]), leg, path)
            body = bodies[int(model.geom_bodyid[g])]
            body.add_site(name=site, pos=model.geom_pos[g].copy(), quat=model.geom_quat[g].copy())
            notes.append(f"site {site!r} added at the foot sphere's centre")
        for part in range(3):
            a = _actuator(model, int(joints[leg, part]), path)
            kind = _kind(model, a)
            limits = _torque_range(model, a, kind)
            where = f"actuator {_name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)!r} on {joint_name(names, leg, part)!r}"
            if kind == "other":
                raise _fail(path, f"{where} is not a torque motor or a position servo")
            if limits is None:
                raise _fail(path, f"{where} has no ctrlrange or forcerange: its torque limit is unknown")
            gear = float(model.actuator_gear[a, 0])
            if kind == "motor" and gear == 1.0 and not model.actuator_forcelimited[a]:
                continue
            act = actuators[a]
            act.set_to_motor()
            act.gear = np.array([1.0, 0, 0, 0, 0, 0])
            act.ctrllimited, act.ctrlrange = 1, np.array(limits)
            act.forcelimited, act.forcerange = 0, np.zeros(2)
            notes.append(f"{where}: {'position servo' if kind == 'servo' else f'motor of gear {gear:g}'} made a "
                         f"torque motor of range [{limits[0]:g}, {limits[1]:g}] N m")
    if _floor(model) is None:
        name = "floor" if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor") < 0 else "quad_floor"
        spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], contype=1,
                                conaffinity=1, condim=3, friction=[1.0, 0.005, 0.0001])
        notes.append(f"a floor plane {name!r} added (the file has none)")
    return notes


def _find(model: mujoco.MjModel, names: RobotNamesConfig, path: Path, *, notes: tuple[str, ...]) -> RobotLayout:
    """The layout of a completed model (every check of :func:`_complete` passed)."""
    free = _free_joint(model, path)
    trunk = int(model.jnt_bodyid[free])
    joints = _leg_joints(model, names, path, trunk)
    actuators = np.array([[_actuator(model, int(j), path) for j in leg] for leg in joints])
    feet = np.array([_foot_geom(model, int(joints[leg, 2]), leg, path) for leg in range(4)])
    sites = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site_name(names, leg)) for leg in range(4)])
    floor = _floor(model)
    assert floor is not None and (sites >= 0).all()
    return RobotLayout(trunk_body=trunk, free_joint=free, floor_geom=floor, joints=joints, actuators=actuators,
                       foot_geom=feet, foot_site=sites, thigh_body=model.jnt_bodyid[joints[:, 1]].astype(np.int64),
                       notes=notes)
