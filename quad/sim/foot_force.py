"""The vertical ground force on the feet, as foot force sensors would measure it (the load estimate's input).

MuJoCo's contact forces of the constraint solve that ended the latest step: for every contact of a
foot geom (any collision geom of a body that carries a foot: :func:`foot_mask`) with anything, the
force on it, its world z component, summed. With elliptic
friction cones (the packaged robots') the contact's force is read straight from ``efc_force``
(normal then tangential rows, in the contact frame) by a compiled sum; with pyramidal ones through
``mj_contactForce``, which decodes the pyramid (slower, the same figure).
"""

from __future__ import annotations

import mujoco
import numba
import numpy as np

from quad.robot.model import Robot


def foot_mask(robot: Robot) -> np.ndarray:
    """(ngeom,) bool: True at every geom that can collide on the bodies that carry the feet (the
    foot geoms and, say, a calf's collision capsules, which on the packaged A1 reach the floor beside
    the foot sphere and carry most of the stance force): the ground force on the lower legs."""
    m = robot.model
    foot_bodies = np.unique(m.geom_bodyid[robot.foot_geom])
    mask = np.isin(m.geom_bodyid, foot_bodies) & ((m.geom_contype != 0) | (m.geom_conaffinity != 0))
    mask[robot.foot_geom] = True
    return mask


@numba.njit(cache=True)
def _elliptic_force_z(geom: np.ndarray, frame: np.ndarray, efc_address: np.ndarray, efc_force: np.ndarray,
                      is_foot: np.ndarray) -> float:
    total = 0.0
    for i in range(geom.shape[0]):
        if is_foot[geom[i, 1]]:        # the contact frame's normal points from geom 1 into geom 2
            sign = 1.0
        elif is_foot[geom[i, 0]]:
            sign = -1.0
        else:
            continue
        a = efc_address[i]
        if a < 0:                      # excluded from the solve (margin, not active)
            continue
        total += sign * (efc_force[a] * frame[i, 2] + efc_force[a + 1] * frame[i, 5] + efc_force[a + 2] * frame[i, 8])
    return total


def vertical_foot_force_N(model: mujoco.MjModel, data: mujoco.MjData, is_foot: np.ndarray) -> float:
    """Sum of the world-z ground forces on the foot geoms (is_foot: :func:`foot_mask`), N, upward positive."""
    if data.ncon == 0:
        return 0.0
    contact = data.contact
    if model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC:
        return _elliptic_force_z(contact.geom, contact.frame, contact.efc_address, data.efc_force, is_foot)
    return _decoded_force_z(model, data, is_foot)


def _decoded_force_z(model: mujoco.MjModel, data: mujoco.MjData, is_foot: np.ndarray) -> float:
    """The same sum through mj_contactForce (any cone): the plain reference of the compiled one."""
    total, force = 0.0, np.zeros(6)
    contact = data.contact
    for i in range(data.ncon):
        g1, g2 = contact.geom[i]
        sign = 1.0 if is_foot[g2] else -1.0 if is_foot[g1] else 0.0
        if sign == 0.0 or contact.efc_address[i] < 0:
            continue
        mujoco.mj_contactForce(model, data, i, force)
        frame = contact.frame[i]
        total += sign * (force[0] * frame[2] + force[1] * frame[5] + force[2] * frame[8])
    return total


def leg_of_geom(robot: Robot) -> np.ndarray:
    """(ngeom,) int64: the leg (LEG_NAMES order) whose lower-leg body carries each geom that can
    collide (as :func:`foot_mask`), -1 elsewhere: what each foot force sensor reads."""
    m = robot.model
    out = np.full(m.ngeom, -1, dtype=np.int64)
    mask = foot_mask(robot)
    for leg, geom in enumerate(robot.foot_geom):
        out[(m.geom_bodyid == m.geom_bodyid[geom]) & mask] = leg
    return out


@numba.njit(cache=True)
def _elliptic_leg_forces_z(geom, frame, efc_address, efc_force, leg_of, out):
    out[:] = 0.0
    for i in range(geom.shape[0]):
        leg, sign = leg_of[geom[i, 1]], 1.0
        if leg < 0:
            leg, sign = leg_of[geom[i, 0]], -1.0
        a = efc_address[i]
        if leg < 0 or a < 0:
            continue
        f = efc_force[a] * frame[i, 2] + efc_force[a + 1] * frame[i, 5] + efc_force[a + 2] * frame[i, 8]
        out[leg] += sign * f


def leg_forces_z_N(model: mujoco.MjModel, data: mujoco.MjData, leg_of: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Into ``out`` (4,): each leg's world-z ground force, N, upward positive (leg_of: :func:`leg_of_geom`);
    the per-leg split of :func:`vertical_foot_force_N`."""
    out[:] = 0.0
    if data.ncon == 0:
        return out
    contact = data.contact
    if model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC:
        _elliptic_leg_forces_z(contact.geom, contact.frame, contact.efc_address, data.efc_force, leg_of, out)
        return out
    force = np.zeros(6)
    for i in range(data.ncon):
        g1, g2 = contact.geom[i]
        leg, sign = (leg_of[g2], 1.0) if leg_of[g2] >= 0 else (leg_of[g1], -1.0)
        if leg < 0 or contact.efc_address[i] < 0:
            continue
        mujoco.mj_contactForce(model, data, i, force)
        frame = contact.frame[i]
        out[leg] += sign * (force[0] * frame[2] + force[1] * frame[5] + force[2] * frame[8])
    return out
