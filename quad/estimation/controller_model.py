"""The controller's own model of the robot: what the MPC and the WBIC read of the robot's dynamics
(mass matrix, bias forces, foot positions and Jacobians), computed from the controller's estimate
of the state, not read from a simulator.

It is a MuJoCo model that the controller owns: loaded from robot.model's file (quad.robot.model,
its own MjModel and MjData), updated with MuJoCo's position and velocity stages only (kinematics,
COM frames, the mass matrix, the bias forces: no collision, no contact, no integration). Chosen
over Pinocchio because it runs the very algorithms the simulator runs on the same file: given the
state of an MjData after mj_forward it gives that MjData's observation bit for bit
(tests/test_estimation.py), so the model adds no error of its own; and it adds no dependency. (A
rollout's truth observation, read after mj_step, has kinematics one physics step older than its
qpos: this model computes them from the current state.) A robot's own description reaches it the
same way (an MJCF path in robot.model).
"""

from __future__ import annotations

import mujoco
import numpy as np

from quad.config import Params
from quad.control.locomotion import empty_observation
from quad.control.types import Observation
from quad.robot.model import Robot, robot_of
from quad.sim import observe_kernel


class ControllerModel:
    """robot.model's robot, owned by the controller: ``observe`` fills an Observation (every field
    a view of one quad.control.layout.OBSERVATION record, whole-body ones included) from a state."""

    def __init__(self, params: Params):
        sim = params.sim
        self.robot: Robot = robot_of(sim.control_tick_s / sim.physics_steps_per_tick, params.robot.model,
                                     params.robot.names)
        self.model = self.robot.model
        self.data = mujoco.MjData(self.model)
        self.obs = empty_observation(self.model.nv)
        self.gravity_W = np.array(self.model.opt.gravity, dtype=float)
        r = self.robot
        self._qpos_joints, self._dof_joints = r.qpos_idx.ravel(), r.dof_idx.ravel()
        self._foot_body = self.model.site_bodyid[r.foot_site]
        self.foot_radius_m = r.foot_radius_m
        self._args = (self.data.qpos, self.data.qvel, self.data.xmat, self.data.xpos, self.data.site_xpos,
                      self.data.cdof, self.data.subtree_com, self.data.M, self.data.qfrc_bias, r.observe_index,
                      self.obs.packed)

    def set_state(self, *, p_base_W: np.ndarray, quat_WB: np.ndarray, v_base_W: np.ndarray, w_B: np.ndarray,
                  q: np.ndarray, dq: np.ndarray) -> None:
        """The model's qpos and qvel: base position (3,), orientation (4,) w x y z, world-frame linear
        velocity (3,), trunk-frame angular velocity (3,) (MuJoCo's free joint), joints (12,)."""
        d, qp, dv = self.data, self.robot.free_qpos, self.robot.free_dof
        d.qpos[qp:qp + 3] = p_base_W
        d.qpos[qp + 3:qp + 7] = quat_WB
        d.qpos[self._qpos_joints] = q
        d.qvel[dv:dv + 3] = v_base_W
        d.qvel[dv + 3:dv + 6] = w_B
        d.qvel[self._dof_joints] = dq

    def kinematics(self) -> Observation:
        """Positions and velocities only (kinematics, COM frames): obs's feet, hips, Jacobians and base
        fields; M and h are left as they were. For the filter's measurements."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        observe_kernel.observe_into(*self._args)
        return self.obs

    def contact_point_velocity(self) -> np.ndarray:
        """(4, 3) world-frame velocity of each foot sphere's lowest point (the one that touches a
        level floor), after :meth:`kinematics`: the centre's velocity (obs.v_foot_W) plus the foot
        body's angular velocity crossed with the radius straight down. A foot that rolls without
        slipping holds this point still while its centre moves (by about omega x radius)."""
        mujoco.mj_comVel(self.model, self.data)
        w_W = self.data.cvel[self._foot_body, 0:3]
        down = np.array([0.0, 0.0, -self.foot_radius_m])
        return self.obs.v_foot_W + np.cross(w_W, down)

    def observe(self) -> Observation:
        """Every field of the observation, the mass matrix and bias forces included (what MuJoCo's
        mj_forward computes of them, in its order: kinematics, COM frames, mass matrix, COM
        velocities, recursive Newton-Euler without acceleration)."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_makeM(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_rne(m, d, 0, d.qfrc_bias)
        observe_kernel.observe_into(*self._args)
        return self.obs
