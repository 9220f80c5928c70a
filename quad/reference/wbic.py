"""Whole-body impulse control (WBIC) as the ground-force controller (paper §III, conclusions ii).

After Kim et al., "Highly dynamic quadruped locomotion via whole-body impulse
control and model predictive control" (2019), the controller of the MIT Cheetah
software that the paper builds on. Per tick, over the full floating-base dynamics

    M qdd + h = S^T tau + J_c^T f_r          (nv = 18: base 6, legs 12)

1. Contact constraint: J_c qdd = -Jdot_c qd (taken as 0 here), with the
   dynamically consistent inverse Jbar = M^-1 J^T (J M^-1 J^T)^-1 and the null-space
   projector N_c = I - Jbar_c J_c.
2. Task priority: body orientation, then body (COM) position, then the swing feet.
   Task i runs in the null space of the ones before it:
       J_pre = J_i N_pre,  qdd += Jbar_pre (xdd_i - J_i qdd),  N_pre = N_pre (I - Jbar_pre J_pre),
   xdd_i = a_ff + Kp e + Kd de (orientation and position gains in params, swing-foot
   gains those of the swing controller).
3. Relaxation QP over the floating-base acceleration change d_f (6,) and the
   reaction-force change d_r (3 n_c,):
       min  d_r' W_r d_r + d_f' W_f d_f
       s.t. floating-base rows of  M (qdd + [d_f; 0]) + h = J_c^T (f_mpc + d_r)
            friction pyramid and f_z bounds on f_r = f_mpc + d_r.
   The equality gives d_f in closed form, d_f = M_ff^-1 (J_cf^T (f_mpc + d_r) - r), so
   the QP is over d_r only, solved by OSQP (one workspace per stance-foot count).
4. tau = the joint rows of M (qdd + [d_f; 0]) + h - J_c^T f_r, plus the damping feed-forward
   at the planned joint velocity, plus joint PD towards the joint positions and velocities
   that the same task stack gives at the kinematic level (pseudo-inverses, same priorities).

Everything arrives as arrays (mass matrix, bias forces, Jacobians): no MuJoCo here.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import osqp
import scipy.sparse as sp

from quad.config import WbicConfig
from quad.control import gains, layout
from quad.control.mpc import OK_STATUSES
from quad.control.pyramid import friction_matrix
from quad.control.wbic import kernel as wbic_kernel


@dataclasses.dataclass(frozen=True)
class WbicInput:
    """One tick's data. nv = 18 generalised velocities in MuJoCo's order (base: world linear,
    body angular; then legs). M (nv, nv); h (nv,) bias forces; J_foot (4, 3, nv) world-frame foot
    Jacobians; qd (nv,); R_WB (3, 3); p_com_W, v_com_W (3,); com_W (3,) the COM offset from the
    trunk origin in the world frame; w_W (3,); contact (4,) bool; forces_W (4, 3) MPC forces;
    rpy_des (3,), p_com_des_W, v_com_des_W (3,); p_foot_W, v_foot_W, p_foot_des_W, v_foot_des_W (4, 3);
    q_leg (12,) joint positions; qd_plan (12,) planned joint velocities."""

    M: np.ndarray
    h: np.ndarray
    J_foot: np.ndarray
    qd: np.ndarray
    R_WB: np.ndarray
    p_com_W: np.ndarray
    v_com_W: np.ndarray
    com_W: np.ndarray
    w_W: np.ndarray
    contact: np.ndarray
    forces_W: np.ndarray
    rpy_des: np.ndarray
    p_com_des_W: np.ndarray
    v_com_des_W: np.ndarray
    p_foot_W: np.ndarray
    v_foot_W: np.ndarray
    p_foot_des_W: np.ndarray
    v_foot_des_W: np.ndarray
    q_leg: np.ndarray
    qd_plan: np.ndarray


@dataclasses.dataclass(frozen=True)
class WbicOutput:
    """tau_Nm (12,); forces_W (4, 3) final reaction forces; qdd (nv,) final accelerations;
    q_des, qd_des (12,) joint commands of the kinematic task stack (reference path only); qp_status."""

    tau_Nm: np.ndarray
    forces_W: np.ndarray
    qdd: np.ndarray
    q_des: np.ndarray | None
    qd_des: np.ndarray | None
    qp_status: str


def rotation_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """R = R_z(yaw) R_y(pitch) R_x(roll) (3, 3)."""
    cr, sr = np.cos(rpy[0]), np.sin(rpy[0])
    cp, sp_ = np.cos(rpy[1]), np.sin(rpy[1])
    cy, sy = np.cos(rpy[2]), np.sin(rpy[2])
    return np.array([[cy * cp, cy * sp_ * sr - sy * cr, cy * sp_ * cr + sy * sr],
                     [sy * cp, sy * sp_ * sr + cy * cr, sy * sp_ * cr - cy * sr],
                     [-sp_, cp * sr, cp * cr]])


def orientation_error(R_des: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,), world frame, that takes R to R_des (exact log map)."""
    E = R_des @ R.T
    cos = np.clip((np.trace(E) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    axis = np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    if angle < 1e-9:
        return axis / 2.0
    return axis * (angle / (2.0 * np.sin(angle)))


def weighted_pinv(J: np.ndarray, M_inv: np.ndarray, damping: float) -> np.ndarray:
    """Dynamically consistent inverse M^-1 J^T (J M^-1 J^T + damping I)^-1: (nv, m)."""
    lam = J @ M_inv @ J.T
    return M_inv @ J.T @ np.linalg.inv(lam + damping * np.eye(lam.shape[0]))


def kinematic_pinv(J: np.ndarray, damping: float) -> np.ndarray:
    """Damped pseudo-inverse J^T (J J^T + damping I)^-1: (n, m)."""
    return J.T @ np.linalg.inv(J @ J.T + damping * np.eye(J.shape[0]))


class Wbic:
    """Holds the config and one OSQP workspace per stance-foot count; ``solve`` is per tick."""

    def __init__(self, cfg: WbicConfig, *, mu: float, fz_min: float, fz_max: float,
                 torque_limit_Nm: np.ndarray, damping_Nms_per_rad: float, free_dof: int, leg_dof: np.ndarray):
        """free_dof: the free joint's first dof (base: 3 linear, 3 angular); leg_dof (4, 3) or (12,)
        the leg joints' dofs (quad.robot.model.Robot.free_dof, dof_idx)."""
        self.cfg = cfg
        self.mu, self.fz_min, self.fz_max = mu, fz_min, fz_max
        self.torque_limit_Nm = np.asarray(torque_limit_Nm, dtype=float)
        self.damping = damping_Nms_per_rad
        self._qp: dict[int, osqp.OSQP] = {}
        self._friction: dict[int, sp.csc_matrix] = {}
        self.base = np.arange(free_dof, free_dof + 6)
        self.legs = np.asarray(leg_dof).ravel()
        self.gains = gains.wbic_gains(cfg, mu=mu, fz_min=fz_min, fz_max=fz_max, damping_Nms_per_rad=damping_Nms_per_rad,
                                      torque_limit_Nm=self.torque_limit_Nm, free_dof=free_dof, leg_dof=self.legs)
        self.qp_failures = 0

    def tasks(self, x: WbicInput) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """(J (m, nv), xdd_cmd (m,), position error (m,), desired velocity (m,)) per task,
        highest priority first."""
        cfg = self.cfg
        nv = x.M.shape[0]
        out = []
        # Body orientation: angular velocity w_W = R qd[3:6].
        J_ori = np.zeros((3, nv))
        J_ori[:, self.base[3:]] = x.R_WB
        e_ori = orientation_error(rotation_from_rpy(x.rpy_des), x.R_WB)
        out.append((J_ori, cfg.kp_orientation * e_ori - cfg.kd_orientation * x.w_W, e_ori, np.zeros(3)))
        # Body (COM) position: v_com = v_base + w x c = v_base - [c]x R w_B.
        J_pos = np.zeros((3, nv))
        J_pos[:, self.base[:3]] = np.eye(3)
        c = x.com_W
        skew_c = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
        J_pos[:, self.base[3:]] = -skew_c @ x.R_WB
        e_pos = x.p_com_des_W - x.p_com_W
        out.append((J_pos, cfg.kp_position * e_pos + cfg.kd_position * (x.v_com_des_W - x.v_com_W), e_pos,
                    x.v_com_des_W))
        # Swing feet.
        for leg in np.flatnonzero(~x.contact):
            e = x.p_foot_des_W[leg] - x.p_foot_W[leg]
            xdd = cfg.kp_swing * e + cfg.kd_swing * (x.v_foot_des_W[leg] - x.v_foot_W[leg])
            out.append((x.J_foot[leg], xdd, e, x.v_foot_des_W[leg]))
        return out

    def solve(self, x: WbicInput) -> WbicOutput:
        """One tick, compiled (quad.control.wbic.kernel); same result as :meth:`solve_reference`."""
        nv = x.M.shape[0]
        obs, buf = layout.new_record(layout.OBSERVATION, nv), layout.new_record(layout.TICK, nv)
        o, b = layout.views(obs), layout.views(buf)
        for name, value in (("M", x.M), ("h", x.h), ("J_foot_W", x.J_foot), ("qvel", x.qd), ("R_WB", x.R_WB),
                            ("w_W", x.w_W), ("p_foot_W", x.p_foot_W), ("v_foot_W", x.v_foot_W), ("q", x.q_leg)):
            o[name][...] = value
        b["state"][3:6], b["state"][9:12] = x.p_com_W, x.v_com_W
        b["reference"][0:3], b["reference"][9:12] = x.rpy_des, x.v_com_des_W
        for name, value in (("com_W", x.com_W), ("contact", x.contact), ("forces_mpc_W", x.forces_W),
                            ("p_foot_des_W", x.p_foot_des_W), ("v_foot_des_W", x.v_foot_des_W),
                            ("qd_plan", x.qd_plan)):
            b[name][...] = value
        ok, _ = wbic_kernel.wbic_packed(obs, buf, np.asarray(x.p_com_des_W, dtype=float), self.gains)
        if not ok:
            self.qp_failures += 1
        return WbicOutput(tau_Nm=b["tau_Nm"].copy(), forces_W=b["forces_W"].copy(), qdd=b["qdd"].copy(),
                          q_des=None, qd_des=None,
                          qp_status="solved" if ok else "active set did not converge")

    def solve_reference(self, x: WbicInput) -> WbicOutput:
        """The plain numpy version, relaxation QP by OSQP: the reference the kernel is tested against."""
        cfg = self.cfg
        nv = x.M.shape[0]
        stance = np.flatnonzero(x.contact)
        M_inv = np.linalg.inv(x.M)
        eye = np.eye(nv)
        tasks = self.tasks(x)
        # 1. Contact constraint (acceleration and kinematic levels).
        if stance.size:
            J_c = x.J_foot[stance].reshape(-1, nv)
            N_pre = eye - weighted_pinv(J_c, M_inv, cfg.pinv_damping) @ J_c
            N_kin = eye - kinematic_pinv(J_c, cfg.pinv_damping) @ J_c
        else:
            J_c = np.zeros((0, nv))
            N_pre, N_kin = eye.copy(), eye.copy()
        qdd = np.zeros(nv)
        dq = np.zeros(nv)
        qd_cmd = np.zeros(nv)
        # 2. Task priority.
        for J, xdd, err, xd_des in tasks:
            J_pre = J @ N_pre
            Jbar = weighted_pinv(J_pre, M_inv, cfg.pinv_damping)
            qdd = qdd + Jbar @ (xdd - J @ qdd)
            N_pre = N_pre @ (eye - Jbar @ J_pre)
            J_kin = J @ N_kin
            J_kin_pinv = kinematic_pinv(J_kin, cfg.pinv_damping)
            dq = dq + J_kin_pinv @ (err - J @ dq)
            qd_cmd = qd_cmd + J_kin_pinv @ (xd_des - J @ qd_cmd)
            N_kin = N_kin @ (eye - J_kin_pinv @ J_kin)
        # 3. Relaxation QP, then 4. torques.
        f_mpc = x.forces_W[stance].ravel()
        residual = x.M @ qdd + x.h                        # (nv,) without contact forces
        status = "no stance"
        d_r = np.zeros(f_mpc.size)
        if stance.size:
            J_cf = J_c[:, self.base]                       # (3 n_c, 6)
            M_ff = x.M[np.ix_(self.base, self.base)]
            A = np.linalg.solve(M_ff, J_cf.T)              # d_f = A (f_mpc + d_r) - b
            b = np.linalg.solve(M_ff, residual[self.base])
            bias = A @ f_mpc - b                           # d_f at d_r = 0
            W_f = np.asarray(cfg.weight_floating_base)
            H = np.diag(np.full(f_mpc.size, cfg.weight_reaction_force)) + A.T @ (W_f[:, None] * A)
            g = A.T @ (W_f * bias)
            d_r, status = self._relax(H, g, f_mpc)
        f_r = f_mpc + d_r
        d_f = np.zeros(6)
        if stance.size:
            d_f = A @ f_r - b
        qdd_final = qdd.copy()
        qdd_final[self.base] += d_f
        tau_full = x.M @ qdd_final + x.h - J_c.T @ f_r
        q_des = x.q_leg + dq[self.legs]
        qd_des = qd_cmd[self.legs]
        kp_joint = np.tile(cfg.kp_joint_Nm_per_rad, 4)
        kd_joint = np.tile(cfg.kd_joint_Nms_per_rad, 4)
        tau = (tau_full[self.legs] + self.damping * x.qd_plan + kp_joint * (q_des - x.q_leg)
               + kd_joint * (qd_des - x.qd[self.legs]))
        forces = np.zeros((4, 3))
        forces[stance] = f_r.reshape(-1, 3)
        return WbicOutput(tau_Nm=np.clip(tau, -self.torque_limit_Nm, self.torque_limit_Nm), forces_W=forces,
                          qdd=qdd_final, q_des=q_des, qd_des=qd_des, qp_status=status)

    def _relax(self, H: np.ndarray, g: np.ndarray, f_mpc: np.ndarray) -> tuple[np.ndarray, str]:
        """min 1/2 d' (2H) d + (2g)' d  s.t. f_mpc + d in the pyramid and the f_z bounds."""
        n = g.size
        n_f = n // 3
        if n_f not in self._friction:
            self._friction[n_f] = friction_matrix(n_f, self.mu)
        A = self._friction[n_f]
        base = A @ f_mpc
        lower = np.tile([-np.inf, -np.inf, -np.inf, -np.inf, self.fz_min], n_f) - base
        upper = np.tile([0.0, 0.0, 0.0, 0.0, self.fz_max], n_f) - base
        if n not in self._qp:
            solver = osqp.OSQP()
            dense_upper = sp.triu(sp.csc_matrix(np.ones((n, n))), format="csc")
            dense_upper.data[:] = (2.0 * H)[np.tril_indices(n)]
            solver.setup(P=dense_upper, q=2.0 * g, A=A, l=lower, u=upper, verbose=False, eps_abs=1e-6,
                         eps_rel=1e-6, max_iter=4000, polishing=False, adaptive_rho_interval=25)
            self._qp[n] = solver
        else:
            solver = self._qp[n]
            solver.update(Px=(2.0 * H)[np.tril_indices(n)], q=2.0 * g, l=lower, u=upper)
        result = solver.solve(raise_error=False)
        if result.info.status not in OK_STATUSES or not np.all(np.isfinite(result.x)):
            self.qp_failures += 1
            return np.zeros(n), result.info.status
        return result.x, result.info.status
