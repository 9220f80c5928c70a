"""The robot's MjModel (quad.robot.mjcf: a packaged robot or a user's MJCF) and a Robot view of its layout."""

from __future__ import annotations

import copy
import functools

import mujoco
import numpy as np

from quad.config.controller import RobotNamesConfig
from quad.control import layout
from quad.control.layout import INT
from quad.robot.mjcf import MENAGERIE_NAMES, RobotLayout, load_robot, mjcf_source

JOINTS_PER_LEG = ("hip", "thigh", "calf")


def mjcf_path(model: str = "go2") -> str:
    """Path of robot.model's MJCF (a packaged robot's, floor scene included, or the path given)."""
    return str(mjcf_source(model))


def load_model(timestep_s: float, model: str = "go2", names: RobotNamesConfig = MENAGERIE_NAMES) -> mujoco.MjModel:
    """A new model of robot.model (own memory) with the given physics timestep (s)."""
    out = copy.copy(load_robot(model, names).model)
    out.opt.timestep = timestep_s
    return out


def robot_of(timestep_s: float, model: str = "go2", names: RobotNamesConfig = MENAGERIE_NAMES) -> Robot:
    """A Robot on a new model of robot.model (:func:`load_model`)."""
    return Robot(load_model(timestep_s, model, names), load_robot(model, names).layout)


def observe_index_table(chain_width: int, nv: int, nnz: int) -> tuple:
    """The record (quad.control.layout) of a model's indices that the compiled observation reads
    (legs in LEG_NAMES order): base_body, free_qpos, free_dof, root_body; qpos_idx, dof_idx (12,)
    leg joints; foot_site, shoulder_body (4,); foot_chain_dofs (4, chain_width) the dofs of each
    foot's kinematic chain (mj_jac's order, -1 padded); M_rownnz, M_rowadr (nv,), M_colind (nnz,):
    the CSR layout of data.M."""
    return (("base_body", (), INT), ("free_qpos", (), INT), ("free_dof", (), INT), ("root_body", (), INT),
            ("qpos_idx", (12,), INT), ("dof_idx", (12,), INT), ("foot_site", (4,), INT), ("shoulder_body", (4,), INT),
            ("foot_chain_dofs", (4, chain_width), INT), ("M_rownnz", (nv,), INT), ("M_rowadr", (nv,), INT),
            ("M_colind", (nnz,), INT))


class Robot:
    """A model's layout (quad.robot.mjcf.RobotLayout) as the controller reads it, legs in LEG_NAMES order.

    qpos_idx, dof_idx, actuator_idx: (4, 3) int, joints hip/thigh/calf; foot_site, foot_geom (4,);
    shoulder_body (4,) thigh bodies; torque_limit_Nm (12,) from the actuators' ctrlrange (torque
    motors of gear 1: the loader makes them so); foot_radius_m of the FL foot sphere.
    """

    def __init__(self, model: mujoco.MjModel, robot_layout: RobotLayout):
        self.model = model
        self.layout = robot_layout
        self.base_body = robot_layout.trunk_body
        self.free_qpos = int(model.jnt_qposadr[robot_layout.free_joint])
        self.free_dof = int(model.jnt_dofadr[robot_layout.free_joint])
        joints = robot_layout.joints
        self.qpos_idx = model.jnt_qposadr[joints].astype(np.int64)
        self.dof_idx = model.jnt_dofadr[joints].astype(np.int64)
        self.actuator_idx = robot_layout.actuators.copy()
        self.leg_rows = np.arange(4)[:, None]  # for gathering per-leg Jacobian columns
        self.foot_site = robot_layout.foot_site.copy()
        self.foot_geom = robot_layout.foot_geom.copy()
        self.floor_geom = robot_layout.floor_geom
        self.shoulder_body = robot_layout.thigh_body.copy()
        self.torque_limit_Nm = model.actuator_ctrlrange[self.actuator_idx.ravel(), 1].copy()
        self.foot_radius_m = float(model.geom_size[self.foot_geom[0], 0])

    @functools.cached_property
    def observe_index(self) -> np.ndarray:
        """The (1,) record of :func:`observe_index_table`: the indices the compiled observation
        (quad.sim.observe_kernel) needs (foot dof chains as in mj_jac)."""
        model = self.model
        chains = []
        for site in self.foot_site:
            body = int(model.site_bodyid[site])
            while body > 0 and model.body_dofnum[body] == 0:
                body = int(model.body_parentid[body])
            dof = int(model.body_dofadr[body] + model.body_dofnum[body] - 1)
            chain = []
            while dof >= 0:
                chain.append(dof)
                dof = int(model.dof_parentid[dof])
            chains.append(chain)
        width = max(len(c) for c in chains)
        chain_dofs = np.full((4, width), -1, dtype=np.int64)
        for leg, chain in enumerate(chains):
            chain_dofs[leg, :len(chain)] = chain
        table = observe_index_table(width, model.nv, model.M_colind.size)
        return layout.filled(table, {
            "base_body": self.base_body, "free_qpos": self.free_qpos, "free_dof": self.free_dof,
            "root_body": int(model.body_rootid[model.site_bodyid[self.foot_site[0]]]),
            "qpos_idx": self.qpos_idx.ravel(), "dof_idx": self.dof_idx.ravel(), "foot_site": self.foot_site,
            "shoulder_body": self.shoulder_body, "foot_chain_dofs": chain_dofs, "M_rownnz": model.M_rownnz,
            "M_rowadr": model.M_rowadr, "M_colind": model.M_colind})

    def foot_positions(self, data: mujoco.MjData) -> np.ndarray:
        """Foot centres (4, 3), world frame (a copy)."""
        return data.site_xpos[self.foot_site].copy()

    def hip_positions(self, data: mujoco.MjData) -> np.ndarray:
        """Hip points (4, 3), world frame (a copy): the thigh-joint centres, where a foot stands under.

        This is the abduction joint offset sideways by the hip link (the Go2's: 0.0955 m), so footholds
        planned from it keep the stance width of the standing pose.
        """
        return data.xpos[self.shoulder_body].copy()

    def foot_jacobians(self, data: mujoco.MjData) -> np.ndarray:
        """Translational foot Jacobians (4, 3, nv), world frame, w.r.t. MuJoCo's qvel."""
        out = np.empty((4, 3, self.model.nv))
        for i, site in enumerate(self.foot_site):
            mujoco.mj_jacSite(self.model, data, out[i], None, int(site))
        return out
