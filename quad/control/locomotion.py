"""The locomotion controller: gait + MPC + swing + stance, stepped once per control tick.

The MPC is re-solved every ``ticks_per_mpc`` ticks (13 x 1.8 ms = one 23.4 ms
MPC step by default); in between, the first step's forces of the latest plan
are applied. Everything the controller remembers between ticks lives in one
:class:`ControllerState` with named fields.

Body state (12,), eq. 6 order: [roll, pitch, yaw, p_com (3), w_W (3), v_com (3)].
p is the position of the MPC model's COM (robot.com_B_m in the trunk frame),
so the height the controller regulates, and that error norms measure, is the
COM height, about 2 cm below the trunk origin.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quad.config import Params
from quad.control import kernels, stance, swing
from quad.control.gait import Gait
from quad.control.mpc import ConvexMpc
from quad.control.types import ControlOutput, Observation
from quad.control.wbic import Wbic, WbicInput

STANDARD_GRAVITY_MPS2 = 9.81


@dataclasses.dataclass
class ControllerState:
    """Memory of the controller between ticks (all world frame).

    p_xy_des_W (2,): desired COM xy, integrated from the command; yaw_des_rad; forces_W (4, 3):
    forces of the latest plan's first step; liftoff_W (4, 3): each foot at its last lift-off;
    was_contact (4,) bool; mpc_failures: failed solves so far; last_status: OSQP's last status and
    last_ok whether that solve was usable;
    last_solve_s: wall time of the last MPC build + solve.
    """

    p_xy_des_W: np.ndarray
    yaw_des_rad: float
    forces_W: np.ndarray
    liftoff_W: np.ndarray
    was_contact: np.ndarray
    mpc_failures: int = 0
    last_status: str = ""
    last_ok: bool = True
    last_solve_s: float = 0.0


def body_state(obs: Observation, com_B: np.ndarray) -> np.ndarray:
    """The 12-element body state of eq. 6 from an observation (COM position and velocity)."""
    return _body_state(obs, obs.R_WB @ com_B)


def _body_state(obs: Observation, com_W: np.ndarray) -> np.ndarray:
    """:func:`body_state` given the COM offset from the trunk origin in the world frame (3,)."""
    c, w = com_W.tolist(), obs.w_W.tolist()
    w_cross_c = [w[1] * c[2] - w[2] * c[1], w[2] * c[0] - w[0] * c[2], w[0] * c[1] - w[1] * c[0]]
    return np.concatenate([obs.rpy, obs.p_base_W + com_W, obs.w_W, obs.v_base_W + w_cross_c])


class LocomotionController:
    """Composes the pieces; ``step`` maps (observation, command) to joint torques."""

    def __init__(self, params: Params, *, q_diag: np.ndarray, torque_limit_Nm: np.ndarray):
        self.params = params
        self.set_q(q_diag)
        self.torque_limit_Nm = np.asarray(torque_limit_Nm, dtype=float)
        self.ticks_per_mpc = params.ticks_per_mpc
        self.tick_s = params.sim.control_tick_s
        self.gait = Gait.from_config(params.gait, self.ticks_per_mpc)
        self.mpc = ConvexMpc(params.robot, params.mpc)
        self.com_B = np.asarray(params.robot.com_B_m)
        self.kp_B = np.asarray(params.swing.kp_B_N_per_m)
        self.kd_B = np.asarray(params.swing.kd_B_Ns_per_m)
        self.wbic = (Wbic(params.stance.wbic, mu=params.mpc.friction_coefficient, fz_min=params.mpc.force_z_min_N,
                          fz_max=params.mpc.force_z_max_N, torque_limit_Nm=self.torque_limit_Nm,
                          damping_Nms_per_rad=params.robot.joint_damping_Nms_per_rad)
                     if params.control.stance == "wbic" else None)
        self.state: ControllerState | None = None

    def set_q(self, q_diag: np.ndarray) -> None:
        """Use another Q diagonal (12,) from the next MPC solve on (a Q schedule follows the command)."""
        q_diag = np.asarray(q_diag, dtype=float)
        if q_diag.shape != (12,) or not np.all(np.isfinite(q_diag)) or np.any(q_diag < 0):
            raise ValueError(f"q_diag: expected 12 finite non-negative weights, got {q_diag!r}")
        self.q_diag = q_diag.copy()

    def _wbic_input(self, obs: Observation, x: np.ndarray, com_W: np.ndarray, ref: np.ndarray, contact: np.ndarray,
                    forces_W: np.ndarray, p_des: np.ndarray, v_des: np.ndarray, qd_plan: np.ndarray) -> WbicInput:
        if obs.M is None:
            raise ValueError("control.stance = wbic needs observations with the mass matrix (observe(whole_body=True))")
        clamp = self.params.mpc.position_error_clamp_m
        p_des_com = ref[3:6].copy()
        p_des_com[:2] = np.clip(p_des_com[:2], x[3:5] - clamp, x[3:5] + clamp)
        return WbicInput(M=obs.M, h=obs.h, J_foot=obs.J_foot_W, qd=obs.qvel, R_WB=obs.R_WB, p_com_W=x[3:6],
                         v_com_W=x[9:12], com_W=com_W, w_W=obs.w_W, contact=contact,
                         forces_W=forces_W, rpy_des=ref[0:3], p_com_des_W=p_des_com, v_com_des_W=ref[9:12],
                         p_foot_W=obs.p_foot_W, v_foot_W=obs.v_foot_W, p_foot_des_W=p_des, v_foot_des_W=v_des,
                         q_leg=obs.q, qd_plan=qd_plan)

    def reset(self, obs: Observation) -> None:
        """Start from the robot as observed: desired xy and yaw where it is, every foot planted."""
        x = body_state(obs, self.com_B)
        self.state = ControllerState(
            p_xy_des_W=x[3:5].copy(), yaw_des_rad=float(obs.rpy[2]), forces_W=np.zeros((4, 3)),
            liftoff_W=obs.p_foot_W.copy(), was_contact=np.ones(4, dtype=bool))
        self.mpc = ConvexMpc(self.params.robot, self.params.mpc)

    def reference(self, v_cmd_W: np.ndarray) -> np.ndarray:
        """Desired body state (12,) now: level, desired yaw and height, commanded velocity."""
        st = self.state
        return np.array([0.0, 0.0, st.yaw_des_rad, st.p_xy_des_W[0], st.p_xy_des_W[1],
                         self.params.mpc.desired_height_m, 0.0, 0.0, 0.0, v_cmd_W[0], v_cmd_W[1], 0.0])

    def step(self, obs: Observation, v_cmd_xy: np.ndarray) -> ControlOutput:
        """One control tick. v_cmd_xy (2,) commanded COM velocity in the world frame, m/s."""
        if self.state is None:
            self.reset(obs)
        st, p, gait = self.state, self.params, self.gait
        tick = obs.tick
        v_cmd_W = np.array([v_cmd_xy[0], v_cmd_xy[1], 0.0])
        com_W = obs.R_WB @ self.com_B
        x = _body_state(obs, com_W)
        ref = self.reference(v_cmd_W)

        since_touchdown = gait.ticks_since_touchdown(tick)
        contact = since_touchdown < gait.stance_ticks
        lifted = st.was_contact & ~contact
        st.liftoff_W[lifted] = obs.p_foot_W[lifted]
        st.was_contact = contact

        solved = tick % self.ticks_per_mpc == 0
        if solved:
            self._solve_mpc(obs, x, v_cmd_W, ref)
        forces_W = st.forces_W * contact[:, None]

        tau = np.empty(12)
        p_des = np.empty((4, 3))
        v_des = np.empty((4, 3))
        foothold_W = np.empty((4, 3))
        qd_plan = np.empty(12)
        sw = p.swing
        kernels.leg_control(
            contact, obs.p_foot_W, obs.v_foot_W, obs.p_hip_W, st.liftoff_W, since_touchdown, x[9:12], v_cmd_W,
            obs.R_WB, forces_W, obs.J_leg_W, obs.J_base_W, obs.qd, obs.tau_bias, gait.cycle_ticks,
            gait.stance_ticks, self.tick_s, sw.raibert_gain_s, sw.foothold_max_offset_m, sw.apex_height_m,
            self.kp_B, self.kd_B, p.stance.kd_N_s_per_m, p.robot.joint_damping_Nms_per_rad,
            self.torque_limit_Nm, tau, p_des, v_des, foothold_W, qd_plan)
        forces_mpc_W = forces_W
        if self.wbic is not None:
            result = self.wbic.solve(self._wbic_input(obs, x, com_W, ref, contact, forces_W, p_des, v_des, qd_plan))
            tau, forces_W = result.tau_Nm, result.forces_W

        st.p_xy_des_W = st.p_xy_des_W + v_cmd_W[:2] * self.tick_s
        return ControlOutput(tau_Nm=tau, forces_W=forces_W, forces_mpc_W=forces_mpc_W, contact=contact,
                             p_foot_des_W=p_des, foothold_W=foothold_W, state=x, reference=ref, mpc_solved=solved)

    def _footholds(self, obs: Observation, x: np.ndarray, v_cmd_W: np.ndarray, time_ahead_s: np.ndarray,
                   ground_z: np.ndarray) -> np.ndarray:
        sw = self.params.swing
        return swing.footholds(p_hip_W=obs.p_hip_W, v_W=x[9:12], v_cmd_W=v_cmd_W, time_ahead_s=time_ahead_s,
                               stance_s=self.gait.stance_ticks * self.tick_s, gain_s=sw.raibert_gain_s,
                               max_offset_m=sw.foothold_max_offset_m, ground_z_m=ground_z)

    def _solve_mpc(self, obs: Observation, x: np.ndarray, v_cmd_W: np.ndarray, ref: np.ndarray) -> None:
        st, cfg, gait = self.state, self.params.mpc, self.gait
        n = cfg.horizon_steps
        tick = obs.tick
        ticks = tick + self.ticks_per_mpc * np.arange(n)                 # (N,) start of each MPC step
        contacts = gait.contact(ticks)                                   # (N, 4)
        touchdown = ticks[:, None] - gait.ticks_since_touchdown(ticks)   # (N, 4)
        ground_z = np.where(gait.contact(tick), obs.p_foot_W[:, 2], st.liftoff_W[:, 2])
        planned = self._footholds(obs, x, v_cmd_W, (touchdown - tick) * self.tick_s,
                                  np.broadcast_to(ground_z, (n, 4)))     # (N, 4, 3)
        planted = contacts & (touchdown <= tick)
        p_feet = np.where(planted[:, :, None], obs.p_foot_W[None], planned)

        t_k = cfg.step_s * np.arange(n + 1)[:, None]                     # (N+1, 1)
        origin = np.append(x[3:5], x[5])
        p_com_plan = origin + t_k * v_cmd_W                             # (N+1, 3) arms of u(k) use row k
        clamp = cfg.position_error_clamp_m
        xy_start = np.clip(ref[3:5], x[3:5] - clamp, x[3:5] + clamp)
        x_ref = np.broadcast_to(ref, (n, 12)).copy()
        x_ref[:, 3:5] = xy_start + t_k[1:] * v_cmd_W[:2]
        x0 = np.append(x, STANDARD_GRAVITY_MPS2)
        sol = self.mpc.solve(x0=x0, x_ref=x_ref, r_W=p_feet - p_com_plan[:n, None, :], contacts=contacts,
                             yaw=st.yaw_des_rad, q_diag=self.q_diag)
        st.forces_W = sol.forces_W[0].copy()
        st.mpc_failures = self.mpc.failures
        st.last_status = sol.status
        st.last_ok = sol.ok
        st.last_solve_s = sol.solve_s


def reference_leg_control(controller: LocomotionController, obs: Observation, v_cmd_W: np.ndarray,
                          x: np.ndarray, forces_W: np.ndarray, since_touchdown: np.ndarray):
    """The per-tick leg control of :func:`quad.control.kernels.leg_control`, written with the
    pure numpy functions of swing.py and stance.py; the plain reference the kernel is tested
    against. Returns (tau (12,), p_des (4, 3), foothold (4, 3))."""
    st, p, gait = controller.state, controller.params, controller.gait
    tick_s = controller.tick_s
    contact = since_touchdown < gait.stance_ticks
    ground_z = np.where(contact, obs.p_foot_W[:, 2], st.liftoff_W[:, 2])
    to_touchdown_s = ((gait.cycle_ticks - since_touchdown) % gait.cycle_ticks) * tick_s
    sw = p.swing
    foothold_W = swing.footholds(p_hip_W=obs.p_hip_W, v_W=x[9:12], v_cmd_W=v_cmd_W, time_ahead_s=to_touchdown_s,
                                 stance_s=gait.stance_ticks * tick_s, gain_s=sw.raibert_gain_s,
                                 max_offset_m=sw.foothold_max_offset_m, ground_z_m=ground_z)
    p_swing, v_swing = swing.trajectory(p_start_W=st.liftoff_W, p_end_W=foothold_W,
                                        progress=gait.swing_progress_from(since_touchdown),
                                        swing_s=gait.swing_ticks * tick_s, apex_m=sw.apex_height_m)
    c = contact[:, None]
    f_swing = swing.pd_force(p_des_W=p_swing, v_des_W=v_swing, p_W=obs.p_foot_W, v_W=obs.v_foot_W, R_WB=obs.R_WB,
                             kp_B=controller.kp_B, kd_B=controller.kd_B)
    f_stance = stance.jtf_foot_forces(forces_W=forces_W, v_foot_W=obs.v_foot_W, kd_N_s_per_m=p.stance.kd_N_s_per_m)
    tau = stance.joint_torques(obs.J_leg_W, np.where(c, f_stance, f_swing))
    # Damping is fed forward at the joint velocity the plan expects: base moving at the commanded
    # velocity without rotating, stance feet still, swing feet on their trajectory. (The measured
    # base velocity would cancel the joints' physical damping of oscillations.)
    qd_plan = stance.planned_joint_velocity(J_leg_W=obs.J_leg_W, J_base_W=obs.J_base_W,
                                            qvel_base=np.concatenate([v_cmd_W, np.zeros(3)]),
                                            v_foot_plan_W=np.where(c, 0.0, v_swing), qd_measured=obs.qd)
    tau = tau.ravel() + obs.tau_bias + p.robot.joint_damping_Nms_per_rad * qd_plan.ravel()
    return (np.clip(tau, -controller.torque_limit_Nm, controller.torque_limit_Nm), np.where(c, obs.p_foot_W, p_swing),
            foothold_W)
