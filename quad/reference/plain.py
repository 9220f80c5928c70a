"""Plain references of fast paths in control, sim and metrics (tests only, like the rest of quad.reference).

Each is the straightforward way to compute what a compiled or fused function of quad computes;
the tests assert the two agree.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from quad.control.srbd import N_STATE
from quad.control.types import Observation
from quad.metrics import COMPOSITE_ELEMENTS
from quad.robot.model import Robot
from quad.sim.load_estimate import LoadEstimator
from quad.sim.rollout import rpy_from_matrix


def observe_reference(robot: Robot, data: mujoco.MjData, tick: int, *, whole_body: bool = False) -> Observation:
    """quad.sim.rollout.observe written with mj_jacSite, mj_fullM and numpy: the reference it is tested
    against."""
    qp, dv = robot.free_qpos, robot.free_dof
    qpos, qvel = data.qpos.copy(), data.qvel.copy()      # fields below are views of these private copies
    R_WB = data.xmat[robot.base_body].reshape(3, 3).copy()
    jac = robot.foot_jacobians(data)
    dof = robot.dof_idx
    return Observation(
        tick=tick, rpy=rpy_from_matrix(R_WB), R_WB=R_WB, p_base_W=qpos[qp:qp + 3], v_base_W=qvel[dv:dv + 3],
        w_W=R_WB @ qvel[dv + 3:dv + 6], q=qpos[robot.qpos_idx.ravel()], qd=qvel[dof.ravel()],
        p_foot_W=robot.foot_positions(data), v_foot_W=jac @ qvel,
        J_leg_W=np.ascontiguousarray(jac[robot.leg_rows, :, dof].transpose(0, 2, 1)),
        J_base_W=jac[:, :, dv:dv + 6].copy(),
        qvel_base=qvel[dv:dv + 6], p_hip_W=robot.hip_positions(data), tau_bias=data.qfrc_bias[dof.ravel()],
        **(_whole_body(robot, data, jac, qvel) if whole_body else {}))


def _whole_body(robot: Robot, data: mujoco.MjData, jac: np.ndarray, qvel: np.ndarray) -> dict:
    M = np.empty((robot.model.nv, robot.model.nv))
    mujoco.mj_fullM(robot.model, data, M)
    return {"M": M, "h": data.qfrc_bias.copy(), "J_foot_W": jac, "qvel": qvel}


@njit(cache=False)
def mtv(a, x):
    """a.T @ x for a (k, n), x (k,), summed over k in order (the WBIC kernel's order, so the plain
    matrix form gives its bytes)."""
    k, n = a.shape
    out = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for p in range(k):
            acc += a[p, i] * x[p]
        out[i] = acc
    return out


@njit(cache=False)
def mtm(a, b):
    """a.T @ b for a (k, n), b (k, m), summed over k in order."""
    k, n = a.shape
    m = b.shape[1]
    out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for p in range(k):
                acc += a[p, i] * b[p, j]
            out[i, j] = acc
    return out


def free_response(a_c: np.ndarray, dt: float, x0: np.ndarray, n_steps: int) -> np.ndarray:
    """x(k) = A_d^k x0 for k = 1..n_steps: (n_steps, 13), exact by nilpotency."""
    t = dt * np.arange(1, n_steps + 1)[:, None]
    a_x0 = a_c @ x0
    return x0 + t * a_x0 + (t * t / 2.0) * (a_c @ a_x0)


def a_power(a_c: np.ndarray, dt: float, n: np.ndarray) -> np.ndarray:
    """A_d^n = exp(A_c n dt) for integer powers n (k,) -> (k, 13, 13), exact by nilpotency."""
    t = np.asarray(n, dtype=float)[:, None, None] * dt
    return np.eye(N_STATE) + a_c * t + (a_c @ a_c) * (t * t / 2.0)


def composite_from_table(table_norms: np.ndarray) -> float:
    """Composite of 10 norms already in the Tables III/V order (height, v, rpy, w)."""
    table_norms = np.asarray(table_norms, dtype=float)
    if table_norms.shape != (len(COMPOSITE_ELEMENTS),):
        raise ValueError(f"expected the 10 norms of Tables III/V, got shape {table_norms.shape}")
    return float(np.linalg.norm(table_norms))


def estimate_trace(force_z_N: np.ndarray, accel_z_mps2: np.ndarray, **kwargs) -> np.ndarray:
    """The estimate (T,) after each tick of a recorded trace (T,) (kwargs: LoadEstimator's)."""
    est = LoadEstimator(**kwargs)
    return np.array([est.update(float(f), float(a)) for f, a in zip(force_z_N, accel_z_mps2, strict=True)])
