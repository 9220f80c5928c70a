"""The Go2 MJCF shipped with the package and a Robot view that resolves legs by name."""

from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from quad.config import LEG_NAMES
from quad.control import layout
from quad.control.layout import INT

JOINTS_PER_LEG = ("hip", "thigh", "calf")


def mjcf_path() -> Path:
    """Path of the packaged Go2 MJCF (floor scene included)."""
    return Path(str(resources.files("quad.robot") / "go2.xml"))


@functools.lru_cache(maxsize=1)
def _mjcf_text() -> str:
    return mjcf_path().read_text()


def load_model(timestep_s: float) -> mujoco.MjModel:
    """A new Go2 model (own memory) with the given physics timestep (s)."""
    model = mujoco.MjModel.from_xml_string(_mjcf_text())
    model.opt.timestep = timestep_s
    return model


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
    """Name-resolved indices into a Go2 MjModel, legs in LEG_NAMES order.

    qpos_idx, dof_idx, actuator_idx: (4, 3) int, joints hip/thigh/calf; foot_site (4,);
    shoulder_body (4,) thigh bodies; torque_limit_Nm (12,) from the actuators' ctrlrange.
    """

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.base_body = model.body("base").id
        self.free_qpos = int(model.jnt_qposadr[model.joint("root").id])
        self.free_dof = int(model.jnt_dofadr[model.joint("root").id])
        joints = [[model.joint(f"{leg}_{j}_joint").id for j in JOINTS_PER_LEG] for leg in LEG_NAMES]
        self.qpos_idx = np.array([[model.jnt_qposadr[j] for j in leg] for leg in joints])
        self.dof_idx = np.array([[model.jnt_dofadr[j] for j in leg] for leg in joints])
        self.actuator_idx = np.array([[model.actuator(f"{leg}_{j}").id for j in JOINTS_PER_LEG] for leg in LEG_NAMES])
        self.leg_rows = np.arange(len(LEG_NAMES))[:, None]  # for gathering per-leg Jacobian columns
        self.foot_site = np.array([model.site(f"{leg}_foot").id for leg in LEG_NAMES])
        self.foot_geom = np.array([model.geom(leg).id for leg in LEG_NAMES])
        self.shoulder_body = np.array([model.body(f"{leg}_thigh").id for leg in LEG_NAMES])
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

        This is the abduction joint offset sideways by the hip link (0.0955 m), so footholds
        planned from it keep the stance width of the standing pose.
        """
        return data.xpos[self.shoulder_body].copy()

    def foot_jacobians(self, data: mujoco.MjData) -> np.ndarray:
        """Translational foot Jacobians (4, 3, nv), world frame, w.r.t. MuJoCo's qvel."""
        out = np.empty((4, 3, self.model.nv))
        for i, site in enumerate(self.foot_site):
            mujoco.mj_jacSite(self.model, data, out[i], None, int(site))
        return out
