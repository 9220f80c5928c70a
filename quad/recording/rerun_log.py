"""A logged rollout as a Rerun recording: the robot in 3D beside its time series.

3D (entity ``world``): every body of the MJCF as its collision geometry, moving with its
transform (from the logged base pose and joint angles through MuJoCo's kinematics); feet
coloured by planned contact; ground-reaction arrows; planned footholds; the desired and
actual COM paths. Time series (entity ``plots``): each state element actual vs desired and
its error, the ground forces, the joint torques, the MPC solve time, the payload carried and its
online estimate (``plots/load``, kg; the estimate only where it ran). A default blueprint
lays the 3D view beside the plots. Timeline ``sim_time`` (seconds since the rollout start).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from quad.config import LEG_NAMES, STATE_NAMES
from quad.config.controller import RobotNamesConfig
from quad.recording.mcap_log import LoggedRollout
from quad.robot.mjcf import MENAGERIE_NAMES, load_robot
from quad.robot.model import JOINTS_PER_LEG, Robot, robot_of
from quad.store.io import check_replaceable

ARROW_M_PER_N = 0.004
TIMELINE = "sim_time"


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    return np.asarray(wxyz)[..., [1, 2, 3, 0]]


def body_poses(robot: Robot, log: LoggedRollout) -> tuple[np.ndarray, np.ndarray]:
    """World positions (K, nbody, 3) and quaternions (K, nbody, 4, wxyz) at each logged step."""
    model = robot.model
    data = mujoco.MjData(model)
    k = log.time_s.size
    pos = np.empty((k, model.nbody, 3))
    quat = np.empty((k, model.nbody, 4))
    for i in range(k):
        data.qpos[robot.free_qpos:robot.free_qpos + 3] = log.base_pos_W[i]
        data.qpos[robot.free_qpos + 3:robot.free_qpos + 7] = log.base_quat_WB[i]
        data.qpos[robot.qpos_idx.ravel()] = log.q[i]
        mujoco.mj_kinematics(model, data)
        pos[i], quat[i] = data.xpos, data.xquat
    return pos, quat


def _body_entity(model: mujoco.MjModel, b: int) -> str:
    """A body's entity name: its name, or body_<id> for an unnamed one (a user's MJCF may have those)."""
    return model.body(b).name or f"body_{b}"


def _geometry(model: mujoco.MjModel, g: int):
    size, kind = model.geom_size[g], model.geom_type[g]
    color = model.geom_rgba[g]
    colors = [(np.clip(color, 0, 1) * 255).astype(np.uint8)]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=colors, fill_mode="solid")
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(radii=[[size[0]] * 3], colors=colors, fill_mode="solid")
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=colors, fill_mode="solid")
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], colors=colors)
    return None


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="robot", origin="world", eye_controls=rrb.EyeControls3D(
                position=[-0.9, -1.3, 0.75], look_target=[0.0, 0.0, 0.2], eye_up=[0.0, 0.0, 1.0],
                tracking_entity="world/robot/base")),
            rrb.Vertical(
                rrb.TimeSeriesView(name="state: actual vs desired", origin="plots/state"),
                rrb.TimeSeriesView(name="state error", origin="plots/error"),
                rrb.Tabs(rrb.TimeSeriesView(name="ground forces (N)", origin="plots/forces"),
                         rrb.TimeSeriesView(name="joint torques (N m)", origin="plots/torque"),
                         rrb.TimeSeriesView(name="MPC solve (ms)", origin="plots/mpc"),
                         rrb.TimeSeriesView(name="payload: true and estimated (kg)", origin="plots/load")),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def write_rrd(log: LoggedRollout, path: str | Path, *, recording_id: str, tick_s: float = 0.0018,
              robot_model: str = "go2", names: RobotNamesConfig = MENAGERIE_NAMES) -> Path:
    """Write ``log`` as an .rrd recording with an explicit recording id.

    A ``path`` that exists and is not a regular file (or a symlink to one) is never replaced
    (NotReplaceableError, an OSError), checked before writing and again before the rename.
    """
    path = Path(path)
    check_replaceable(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    rec = rr.RecordingStream("quad", recording_id=recording_id, send_properties=False)
    rec.save(str(partial))
    rec.send_blueprint(blueprint())
    log_to(rec, log, tick_s=tick_s, robot_model=robot_model, names=names)
    rec.flush()
    rec.disconnect()
    check_replaceable(path)
    partial.replace(path)
    return path


def log_to(rec: rr.RecordingStream, log: LoggedRollout, *, tick_s: float = 0.0018, robot_model: str = "go2",
           names: RobotNamesConfig = MENAGERIE_NAMES) -> None:
    """Log a rollout of robot_model (robot.model, named by robot.names) into an open recording stream;
    the entity ``robot`` names the model drawn and the digest of its files (quad.robot.files)."""
    robot = robot_of(tick_s, robot_model, names)
    model = robot.model
    times = rr.TimeColumn(TIMELINE, duration=log.time_s)
    rec.log("robot", rr.TextDocument(f"robot.model: {robot_model}\nrobot files sha256: "
                                     f"{load_robot(robot_model, names).digest}"), static=True)
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    # Static geometry, each geom under its body with its local pose.
    floor = robot.floor_geom
    for g in range(model.ngeom):
        if g == floor:
            continue
        shape = _geometry(model, g)
        if shape is None:
            continue
        body = _body_entity(model, int(model.geom_bodyid[g]))
        entity = f"world/robot/{body}/geom_{g}"
        rec.log(entity, rr.Transform3D(translation=model.geom_pos[g], quaternion=_xyzw(model.geom_quat[g])),
                static=True)
        rec.log(entity, shape, static=True)
    rec.log("world/floor", rr.Boxes3D(half_sizes=[[3.0, 3.0, 0.001]], centers=[[0, 0, -0.001]],
                                      colors=[[90, 100, 110]], fill_mode="solid"), static=True)
    # Moving bodies.
    pos, quat = body_poses(robot, log)
    for b in range(1, model.nbody):
        rec.send_columns(f"world/robot/{_body_entity(model, b)}", indexes=[times],
                         columns=rr.Transform3D.columns(translation=pos[:, b], quaternion=_xyzw(quat[:, b])))
    # Feet, forces, footholds, paths (one row per logged step).
    contact_colors = np.where(log.contact[..., None], [40, 200, 80], [200, 60, 60]).astype(np.uint8)
    for i in range(log.time_s.size):
        rec.set_time(TIMELINE, duration=float(log.time_s[i]))
        rec.log("world/feet", rr.Points3D(log.p_foot_W[i], radii=0.025, colors=contact_colors[i]))
        on = log.contact[i]
        rec.log("world/ground_forces", rr.Arrows3D(origins=log.p_foot_W[i][on],
                                                   vectors=log.forces_W[i][on] * ARROW_M_PER_N,
                                                   colors=[[230, 90, 30]]))
        rec.log("world/footholds", rr.Points3D(log.foothold_W[i], radii=0.015, colors=[[60, 120, 230]]))
    rec.log("world/path/actual", rr.LineStrips3D([log.state[:, 3:6]], colors=[[240, 240, 240]]), static=True)
    rec.log("world/path/desired", rr.LineStrips3D([log.reference[:, 3:6]], colors=[[250, 200, 40]]), static=True)
    # Time series.
    for j, name in enumerate(STATE_NAMES):
        rec.send_columns(f"plots/state/{name}/actual", indexes=[times], columns=rr.Scalars.columns(
            scalars=log.state[:, j]))
        rec.send_columns(f"plots/state/{name}/desired", indexes=[times], columns=rr.Scalars.columns(
            scalars=log.reference[:, j]))
        rec.send_columns(f"plots/error/{name}", indexes=[times], columns=rr.Scalars.columns(
            scalars=log.reference[:, j] - log.state[:, j]))
    for leg, leg_name in enumerate(LEG_NAMES):
        for a, axis in enumerate("xyz"):
            rec.send_columns(f"plots/forces/{leg_name}/f{axis}", indexes=[times],
                             columns=rr.Scalars.columns(scalars=log.forces_W[:, leg, a]))
        for j, joint in enumerate(JOINTS_PER_LEG):
            rec.send_columns(f"plots/torque/{leg_name}_{joint}", indexes=[times],
                             columns=rr.Scalars.columns(scalars=log.tau_Nm[:, 3 * leg + j]))
    rec.send_columns("plots/mpc/solve_ms", indexes=[times], columns=rr.Scalars.columns(
        scalars=log.mpc_solve_s * 1e3))
    rec.send_columns("plots/load/payload_kg", indexes=[times], columns=rr.Scalars.columns(scalars=log.payload_kg))
    if log.meta.get("load_estimated", False):
        rec.send_columns("plots/load/estimate_kg", indexes=[times],
                         columns=rr.Scalars.columns(scalars=log.load_estimate_kg))
    if log.estimate is not None:          # under the estimator: the estimate beside the truth
        for j, name in enumerate(STATE_NAMES):
            rec.send_columns(f"plots/state/{name}/estimated", indexes=[times], columns=rr.Scalars.columns(
                scalars=log.estimate["estimated_state"][:, j]))
        for a, axis in enumerate("xyz"):
            rec.send_columns(f"plots/estimate/base_v{axis}/true", indexes=[times],
                             columns=rr.Scalars.columns(scalars=log.estimate["base_vel_W"][:, a]))
            rec.send_columns(f"plots/estimate/base_v{axis}/estimated", indexes=[times],
                             columns=rr.Scalars.columns(scalars=log.estimate["estimate_base_vel_W"][:, a]))
            rec.send_columns(f"plots/estimate/base_p{axis}/true", indexes=[times],
                             columns=rr.Scalars.columns(scalars=log.base_pos_W[:, a]))
            rec.send_columns(f"plots/estimate/base_p{axis}/estimated", indexes=[times],
                             columns=rr.Scalars.columns(scalars=log.estimate["estimate_base_pos_W"][:, a]))
