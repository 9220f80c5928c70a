"""Ground-force control: joint torques for the stance legs from the MPC's forces.

``jtf`` is eq. 14, tau = J^T R^T f, written with world-frame Jacobians: a stance
leg pushes on the ground with -f so the ground pushes on the robot with f,
hence tau = J_leg^T (-f). Light Cartesian damping of the (ideally still) foot
is added. A whole-body controller (WBIC) plugs in beside this function: it
takes the same observation, forces and contacts and returns the same (4, 3).
"""

from __future__ import annotations

import contextlib

import numpy as np


def jtf_foot_forces(*, forces_W: np.ndarray, v_foot_W: np.ndarray, kd_N_s_per_m: float) -> np.ndarray:
    """Cartesian force (4, 3) each stance leg applies at its foot: -f - kd v_foot."""
    return -forces_W - kd_N_s_per_m * v_foot_W


def joint_torques(J_leg_W: np.ndarray, foot_force_W: np.ndarray) -> np.ndarray:
    """tau (4, 3) = J_leg^T F per leg, J_leg_W (4, 3, 3), F (4, 3)."""
    return np.einsum("lij,li->lj", J_leg_W, foot_force_W)


def planned_joint_velocity(*, J_leg_W: np.ndarray, J_base_W: np.ndarray, qvel_base: np.ndarray,
                           v_foot_plan_W: np.ndarray, qd_measured: np.ndarray) -> np.ndarray:
    """Leg joint velocities (4, 3) that move each foot at its planned velocity given the base motion.

    Stance feet plan zero velocity (no slip), swing feet their trajectory velocity. A leg whose
    Jacobian is singular keeps its measured velocity.
    """
    rhs = v_foot_plan_W - J_base_W @ qvel_base                       # (4, 3)
    try:
        return np.linalg.solve(J_leg_W, rhs[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = qd_measured.reshape(4, 3).copy()
        for leg in range(4):
            with contextlib.suppress(np.linalg.LinAlgError):
                out[leg] = np.linalg.solve(J_leg_W[leg], rhs[leg])
        return out
