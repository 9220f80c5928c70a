"""One contiguous float64 buffer behind an Observation's arrays and one behind a TickBuffers'.

A compiled call costs about 90 ns per array argument just to unbox it (measured here), and a
tick's kernels would take some 150. With the arrays carved out of one buffer each, a kernel
takes the buffer and carves the same views itself (:func:`observation_views`,
:func:`tick_views`: one layout, used by Python and by the kernels alike).
"""

from __future__ import annotations

from numba import njit

OBSERVATION_FIELDS = ("rpy", "R_WB", "p_base_W", "v_base_W", "w_W", "q", "qd", "p_foot_W", "v_foot_W", "J_leg_W",
                      "J_base_W", "qvel_base", "p_hip_W", "tau_bias", "M", "h", "J_foot_W", "qvel")
TICK_FIELDS = ("state", "reference", "com_W", "tau_Nm", "forces_W", "forces_mpc_W", "p_foot_des_W", "v_foot_des_W",
               "foothold_W", "qd_plan", "qdd")


def observation_size(nv: int) -> int:
    """Length of the buffer of :func:`observation_views` for nv generalised velocities."""
    return 3 + 9 + 3 + 3 + 3 + 12 + 12 + 12 + 12 + 36 + 72 + 6 + 12 + 12 + nv * nv + nv + 12 * nv + nv


def tick_size(nv: int) -> int:
    """Length of the buffer of :func:`tick_views`."""
    return 12 + 12 + 3 + 12 + 12 + 12 + 12 + 12 + 12 + 12 + nv


@njit(cache=True)
def observation_views(flat, nv):
    """Views of ``flat`` (observation_size(nv),) in OBSERVATION_FIELDS order, shaped as in
    :class:`quad.control.types.Observation`."""
    o = 0
    rpy = flat[o:o + 3]
    o += 3
    R_WB = flat[o:o + 9].reshape((3, 3))
    o += 9
    p_base_W = flat[o:o + 3]
    o += 3
    v_base_W = flat[o:o + 3]
    o += 3
    w_W = flat[o:o + 3]
    o += 3
    q = flat[o:o + 12]
    o += 12
    qd = flat[o:o + 12]
    o += 12
    p_foot_W = flat[o:o + 12].reshape((4, 3))
    o += 12
    v_foot_W = flat[o:o + 12].reshape((4, 3))
    o += 12
    J_leg_W = flat[o:o + 36].reshape((4, 3, 3))
    o += 36
    J_base_W = flat[o:o + 72].reshape((4, 3, 6))
    o += 72
    qvel_base = flat[o:o + 6]
    o += 6
    p_hip_W = flat[o:o + 12].reshape((4, 3))
    o += 12
    tau_bias = flat[o:o + 12]
    o += 12
    M = flat[o:o + nv * nv].reshape((nv, nv))
    o += nv * nv
    h = flat[o:o + nv]
    o += nv
    J_foot_W = flat[o:o + 12 * nv].reshape((4, 3, nv))
    o += 12 * nv
    qvel = flat[o:o + nv]
    return (rpy, R_WB, p_base_W, v_base_W, w_W, q, qd, p_foot_W, v_foot_W, J_leg_W, J_base_W, qvel_base, p_hip_W,
            tau_bias, M, h, J_foot_W, qvel)


@njit(cache=True)
def tick_views(flat, nv):
    """Views of ``flat`` (tick_size(nv),) in TICK_FIELDS order, shaped as in
    :class:`quad.control.locomotion.TickBuffers`."""
    state = flat[0:12]
    reference = flat[12:24]
    com_W = flat[24:27]
    tau_Nm = flat[27:39]
    forces_W = flat[39:51].reshape((4, 3))
    forces_mpc_W = flat[51:63].reshape((4, 3))
    p_foot_des_W = flat[63:75].reshape((4, 3))
    v_foot_des_W = flat[75:87].reshape((4, 3))
    foothold_W = flat[87:99].reshape((4, 3))
    qd_plan = flat[99:111]
    qdd = flat[111:111 + nv]
    return (state, reference, com_W, tau_Nm, forces_W, forces_mpc_W, p_foot_des_W, v_foot_des_W, foothold_W, qd_plan,
            qdd)
