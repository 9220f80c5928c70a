"""Compiled observation: what quad.reference.plain.observe_reference copies out of MjData,
computed in one call from MjData's arrays.

MuJoCo's own functions are the reference: the foot Jacobians are those of ``mj_jacSite``
(per dof in the foot's chain, jacp = cdof_lin + cdof_ang x (p_site - subtree_com[root])) and
the mass matrix that of ``mj_fullM`` (the CSR lower triangle of ``data.M``, mirrored); tests
check both on random states. No MuJoCo import here: the caller passes the arrays (views of
MjData, read after mj_forward or mj_step) and the model's indices (the record of
:func:`quad.robot.model.observe_index_table`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def observe_into(qpos, qvel, xmat, xpos, site_xpos, cdof, subtree_com, M_csr, qfrc_bias, index, obs):
    """Fill an observation record ``obs`` ((1,), quad.control.layout.OBSERVATION: the arrays of
    :class:`quad.control.types.Observation`, whole-body ones included) from MjData's arrays;
    ``index`` (1,) the model's indices (quad.robot.model.Robot.observe_index)."""
    nv = qvel.size
    o, ix = obs[0], index[0]
    rpy, R_WB, p_base_W, v_base_W, w_W, q, qd = o.rpy, o.R_WB, o.p_base_W, o.v_base_W, o.w_W, o.q, o.qd
    p_foot_W, v_foot_W, J_leg_W, J_base_W, qvel_base = o.p_foot_W, o.v_foot_W, o.J_leg_W, o.J_base_W, o.qvel_base
    p_hip_W, tau_bias, M, h, J_foot_W, qvel_out = o.p_hip_W, o.tau_bias, o.M, o.h, o.J_foot_W, o.qvel
    base_body, free_qpos, free_dof, root_body = ix.base_body, ix.free_qpos, ix.free_dof, ix.root_body
    qpos_idx, dof_idx, foot_site, shoulder_body = ix.qpos_idx, ix.dof_idx, ix.foot_site, ix.shoulder_body
    foot_chain_dofs, M_rownnz, M_rowadr, M_colind = ix.foot_chain_dofs, ix.M_rownnz, ix.M_rowadr, ix.M_colind
    for i in range(3):
        for j in range(3):
            R_WB[i, j] = xmat[base_body, 3 * i + j]
    rpy[0] = math.atan2(R_WB[2, 1], R_WB[2, 2])
    rpy[1] = -math.asin(min(max(R_WB[2, 0], -1.0), 1.0))
    rpy[2] = math.atan2(R_WB[1, 0], R_WB[0, 0])
    for a in range(3):
        p_base_W[a] = qpos[free_qpos + a]
        v_base_W[a] = qvel[free_dof + a]
    for a in range(6):
        qvel_base[a] = qvel[free_dof + a]
    for i in range(3):
        acc = 0.0
        for j in range(3):
            acc += R_WB[i, j] * qvel[free_dof + 3 + j]
        w_W[i] = acc
    for k in range(12):
        q[k] = qpos[qpos_idx[k]]
        qd[k] = qvel[dof_idx[k]]
        tau_bias[k] = qfrc_bias[dof_idx[k]]
    for i in range(nv):
        qvel_out[i] = qvel[i]
        h[i] = qfrc_bias[i]
    # Mass matrix: data.M holds the lower triangle row by row (CSR).
    for i in range(nv):
        for k in range(M_rownnz[i]):
            adr = M_rowadr[i] + k
            j = M_colind[adr]
            M[i, j] = M_csr[adr]
            M[j, i] = M_csr[adr]
    # Feet: positions, Jacobians (mj_jacSite), velocities; hips.
    J_foot_W[:] = 0.0
    for leg in range(4):
        site = foot_site[leg]
        off = np.empty(3)
        for a in range(3):
            p_foot_W[leg, a] = site_xpos[site, a]
            p_hip_W[leg, a] = xpos[shoulder_body[leg], a]
            off[a] = site_xpos[site, a] - subtree_com[root_body, a]
        for c in range(foot_chain_dofs.shape[1]):
            i = foot_chain_dofs[leg, c]
            if i < 0:
                break
            w0, w1, w2 = cdof[i, 0], cdof[i, 1], cdof[i, 2]
            J_foot_W[leg, 0, i] = cdof[i, 3] + (w1 * off[2] - w2 * off[1])
            J_foot_W[leg, 1, i] = cdof[i, 4] + (w2 * off[0] - w0 * off[2])
            J_foot_W[leg, 2, i] = cdof[i, 5] + (w0 * off[1] - w1 * off[0])
        for a in range(3):
            acc = 0.0
            for i in range(nv):
                acc += J_foot_W[leg, a, i] * qvel[i]
            v_foot_W[leg, a] = acc
            for j in range(3):
                J_leg_W[leg, a, j] = J_foot_W[leg, a, dof_idx[3 * leg + j]]
            for j in range(6):
                J_base_W[leg, a, j] = J_foot_W[leg, a, free_dof + j]
