"""The gains and model indices the compiled tick reads, as two named records (quad.control.layout).

Each field is named after the config entry it holds (quad.config), so the kernels read
``lg.kd_stance_N_s_per_m``, never a position in an array. LEG_GAINS: gait, swing and stance leg
control (quad.control.kernels, tick_kernel); WBIC_GAINS: the whole-body controller
(quad.control.wbic.kernel), with the model's dof columns resolved by name (quad.robot.model.Robot).
"""

from __future__ import annotations

import numpy as np

from quad.config import Params, WbicConfig
from quad.control import layout
from quad.control.layout import INT

LEG_GAINS: layout.Table = (
    ("control_tick_s", ()), ("raibert_gain_s", ()), ("foothold_max_offset_m", ()), ("apex_height_m", ()),
    ("kd_N_s_per_m", ()), ("joint_damping_Nms_per_rad", ()), ("position_error_clamp_m", ()),
    ("desired_height_m", ()), ("kp_B_N_per_m", (3,)), ("kd_B_Ns_per_m", (3,)), ("torque_limit_Nm", (12,)),
    ("com_B_m", (3,)), ("cycle_ticks", (), INT), ("stance_ticks", (), INT), ("offset_ticks", (4,), INT),
)
WBIC_GAINS: layout.Table = (
    ("kp_orientation", ()), ("kd_orientation", ()), ("kp_position", ()), ("kd_position", ()), ("kp_swing", ()),
    ("kd_swing", ()), ("weight_reaction_force", ()), ("pinv_damping", ()), ("friction_coefficient", ()),
    ("force_z_min_N", ()), ("force_z_max_N", ()), ("joint_damping_Nms_per_rad", ()),
    ("weight_floating_base", (6,)), ("kp_joint_Nm_per_rad", (3,)), ("kd_joint_Nms_per_rad", (3,)),
    ("torque_limit_Nm", (12,)), ("max_qp_iterations", (), INT), ("free_dof", (), INT), ("leg_dof", (12,), INT),
)


def leg_gains(params: Params, *, cycle_ticks: int, stance_ticks: int, offset_ticks: np.ndarray,
              torque_limit_Nm: np.ndarray) -> np.ndarray:
    """The (1,) LEG_GAINS record of ``params`` and the gait in ticks (quad.control.gait.Gait)."""
    sw = params.swing
    return layout.filled(LEG_GAINS, {
        "control_tick_s": params.sim.control_tick_s, "raibert_gain_s": sw.raibert_gain_s,
        "foothold_max_offset_m": sw.foothold_max_offset_m, "apex_height_m": sw.apex_height_m,
        "kd_N_s_per_m": params.stance.kd_N_s_per_m,
        "joint_damping_Nms_per_rad": params.robot.joint_damping_Nms_per_rad,
        "position_error_clamp_m": params.mpc.position_error_clamp_m, "desired_height_m": params.mpc.desired_height_m,
        "kp_B_N_per_m": sw.kp_B_N_per_m, "kd_B_Ns_per_m": sw.kd_B_Ns_per_m, "torque_limit_Nm": torque_limit_Nm,
        "com_B_m": params.robot.com_B_m, "cycle_ticks": cycle_ticks, "stance_ticks": stance_ticks,
        "offset_ticks": offset_ticks})


def wbic_gains(cfg: WbicConfig, *, mu: float, fz_min: float, fz_max: float, damping_Nms_per_rad: float,
               torque_limit_Nm: np.ndarray, free_dof: int, leg_dof: np.ndarray) -> np.ndarray:
    """The (1,) WBIC_GAINS record: ``cfg`` (stance.wbic), the MPC's pyramid, the joints' damping and
    limits, and the model's dofs: the free joint's first (base: 3 linear, 3 angular) and the 12 leg
    joints' (LEG_NAMES order, hip/thigh/calf)."""
    return layout.filled(WBIC_GAINS, {
        "kp_orientation": cfg.kp_orientation, "kd_orientation": cfg.kd_orientation, "kp_position": cfg.kp_position,
        "kd_position": cfg.kd_position, "kp_swing": cfg.kp_swing, "kd_swing": cfg.kd_swing,
        "weight_reaction_force": cfg.weight_reaction_force, "pinv_damping": cfg.pinv_damping,
        "friction_coefficient": mu, "force_z_min_N": fz_min, "force_z_max_N": fz_max,
        "joint_damping_Nms_per_rad": damping_Nms_per_rad, "weight_floating_base": cfg.weight_floating_base,
        "kp_joint_Nm_per_rad": cfg.kp_joint_Nm_per_rad, "kd_joint_Nms_per_rad": cfg.kd_joint_Nms_per_rad,
        "torque_limit_Nm": torque_limit_Nm, "max_qp_iterations": cfg.max_qp_iterations, "free_dof": free_dof,
        "leg_dof": np.asarray(leg_dof).ravel()})
