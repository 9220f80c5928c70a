"""The per-tick control written with plain numpy: the oracles that the compiled tick
(quad.control.tick_kernel, quad.control.kernels) is tested against. Tests only.

- :func:`mpc_problem_reference`: the MPC's inputs at a solve (tick_kernel.mpc_problem);
- :func:`reference_leg_control`: the legs' torques and targets (kernels.leg_control), from the pure
  functions of quad.control.swing and quad.control.stance.
"""

from __future__ import annotations

import numpy as np

from quad.control import swing
from quad.control.locomotion import STANDARD_GRAVITY_MPS2, LocomotionController
from quad.control.types import Observation
from quad.reference import stance


def mpc_problem_reference(controller: LocomotionController, obs: Observation, tick: int, x: np.ndarray,
                          v_cmd_W: np.ndarray, ref: np.ndarray) -> dict[str, np.ndarray]:
    """tick_kernel.mpc_problem written with numpy and swing.footholds: the reference it is
    tested against. Returns x0 (13,), x_ref (N, 12), r_W (N, 4, 3), contacts (N, 4)."""
    st, cfg, gait = controller.state, controller.params.mpc, controller.gait
    n = cfg.horizon_steps
    ticks = tick + controller.ticks_per_mpc * np.arange(n)                 # (N,) start of each MPC step
    contacts = gait.contact(ticks)                                   # (N, 4)
    touchdown = ticks[:, None] - gait.ticks_since_touchdown(ticks)   # (N, 4)
    ground_z = np.where(gait.contact(tick), obs.p_foot_W[:, 2], st.liftoff_W[:, 2])
    planned = controller._footholds(obs, x, v_cmd_W, (touchdown - tick) * controller.tick_s,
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
    return {"x0": np.append(x, STANDARD_GRAVITY_MPS2), "x_ref": x_ref, "r_W": p_feet - p_com_plan[:n, None, :],
            "contacts": contacts}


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
