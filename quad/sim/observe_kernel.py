"""Compiled observation: what :func:`quad.sim.rollout.observe_reference` copies out of MjData,
computed in one call from MjData's arrays.

MuJoCo's own functions are the reference: the foot Jacobians are those of ``mj_jacSite``
(per dof in the foot's chain, jacp = cdof_lin + cdof_ang x (p_site - subtree_com[root])) and
the mass matrix that of ``mj_fullM`` (the CSR lower triangle of ``data.M``, mirrored); tests
check both on random states. No MuJoCo import here: the caller passes the arrays (views of
MjData, read after mj_forward or mj_step) and the model's indices (:class:`quad.robot.model.ObserveIndex`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quad.control.layout import observation_views


@njit(cache=True)
def observe_into(qpos, qvel, xmat, xpos, site_xpos, cdof, subtree_com, M_csr, qfrc_bias,
                 base_body, free_qpos, free_dof, root_body, qpos_idx, dof_idx, foot_site, shoulder_body,
                 foot_chain_dofs, M_rownnz, M_rowadr, M_colind, flat):
    """Fill an observation's buffer ``flat`` (quad.control.layout.observation_views: the arrays of
    :class:`quad.control.types.Observation`, whole-body ones included) from MjData's arrays."""
    nv = qvel.size
    (rpy, R_WB, p_base_W, v_base_W, w_W, q, qd, p_foot_W, v_foot_W, J_leg_W, J_base_W, qvel_base, p_hip_W,
     tau_bias, M, h, J_foot_W, qvel_out) = observation_views(flat, nv)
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
