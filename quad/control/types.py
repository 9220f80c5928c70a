"""Arrays in and out of the controller. Legs in LEG_NAMES order, world frame (W) unless named B."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Observation:
    """What the controller reads each tick; the simulator (or a robot) fills it with copies.

    rpy (3,) roll, pitch, yaw (ZYX Euler); R_WB (3, 3) trunk orientation; p_base_W (3,);
    v_base_W (3,); w_W (3,) trunk angular velocity in the world frame; q, qd (12,) joints;
    p_foot_W, v_foot_W (4, 3); J_leg_W (4, 3, 3) foot Jacobian w.r.t. the leg's own joints;
    J_base_W (4, 3, 6) w.r.t. the floating base velocity (MuJoCo's free-joint qvel order:
    world linear, body angular); qvel_base (6,); p_hip_W (4, 3) hip points (thigh-joint centres);
    tau_bias (12,) bias torques (gravity + Coriolis) of the leg joints. For whole-body control
    (filled only when asked): M (18, 18) joint-space mass matrix, h (18,) bias forces, J_foot_W
    (4, 3, 18) full foot Jacobians, qvel (18,). packed: set by a simulator whose arrays are all
    views of one (1,) record of quad.control.layout.OBSERVATION, which compiled callers pass instead.
    """

    tick: int
    rpy: np.ndarray
    R_WB: np.ndarray
    p_base_W: np.ndarray
    v_base_W: np.ndarray
    w_W: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    p_foot_W: np.ndarray
    v_foot_W: np.ndarray
    J_leg_W: np.ndarray
    J_base_W: np.ndarray
    qvel_base: np.ndarray
    p_hip_W: np.ndarray
    tau_bias: np.ndarray
    M: np.ndarray | None = None
    h: np.ndarray | None = None
    J_foot_W: np.ndarray | None = None
    qvel: np.ndarray | None = None
    packed: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class ControlOutput:
    """One tick's command. tau_Nm (12,); forces_W (4, 3) ground forces on the robot in use (MPC's,
    or WBIC's after relaxation); forces_mpc_W (4, 3) the MPC's;
    contact (4,) planned stance; p_foot_des_W (4, 3) swing targets (stance feet: where they are);
    foothold_W (4, 3) planned touchdown points; state (12,) and reference (12,) body state;
    mpc_solved: whether the MPC was solved at this tick."""

    tau_Nm: np.ndarray
    forces_W: np.ndarray
    forces_mpc_W: np.ndarray
    contact: np.ndarray
    p_foot_des_W: np.ndarray
    foothold_W: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    mpc_solved: bool
