"""The params sections that define what a rollout is: the robot model, the simulation, the controller
(gait, swing, stance, MPC) and the logging rates. The collect stage depends on this file (dvc.yaml,
the shard fingerprint); the study's stage sections live in quad/config/study.py."""

from __future__ import annotations

import dataclasses
from typing import Literal

from quad.config.fields import Q_MAX, param


@dataclasses.dataclass(frozen=True)
class RobotNamesConfig:
    """How the MJCF names legs, joints and foot sites (quad.robot.mjcf: Unitree's and Menagerie's by default)."""

    legs: tuple[str, ...] = param("-", doc="the file's names of the FL, FR, RL, RR legs", length=4)
    parts: tuple[str, ...] = param("-", doc="the file's names of the abduction, hip and knee joints", length=3)
    joint: str = param("-", doc="a leg joint's name, from {leg} and {part}")
    foot_site: str = param("-", doc="a foot site's name, from {leg} (added at the foot sphere when absent)")


PACKAGED_ROBOTS: tuple[str, ...] = ("go2", "a1")
"""The robots shipped with quad (quad/robot/<name>.xml), by their robot.model name: the one list."""
STUDY_ROBOT = "go2"
"""The packaged robot the study walks by default, for which the ``reference`` Q set was tuned."""


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """The robot (its MJCF) and the controller's model of it; a figure left null is derived from the
    MJCF at the standing pose (quad.robot.srbd), a number overrides it (the Go2's: Table I)."""

    model: str = param("-", doc="go2 | a1 (packaged) | the path of an MJCF file")
    files_dir: str = param("-", doc="the folder holding the MJCF and every file it reads: a DVC dependency "
                           "of each simulating stage (quad/robot for a packaged robot)")
    names: RobotNamesConfig
    stand_joint_rad: tuple[float, ...] = param("rad", -3.2, 3.2, "hip, thigh, calf angles of the standing pose "
                                               "the feet are placed from (and the derived figures' stance)", length=3)
    mass_kg: float | None = param("kg", 1.0, 200.0, "single-rigid-body mass of the MPC model (null: derived)")
    com_B_m: tuple[float, ...] | None = param("m", -0.5, 0.5, "model COM in the trunk frame (null: derived)",
                                              length=3)
    inertia_B_kgm2: tuple[float, ...] | None = param("kg m^2", 1e-4, 10.0, "principal inertia about the COM "
                                                     "(null: the derived composite's diagonal)", length=3)
    joint_damping_Nms_per_rad: float = param(
        "N m s/rad", 0.0, 20.0, "joint damping fed forward at the planned joint velocity")


@dataclasses.dataclass(frozen=True)
class DisturbanceConfig:
    """Perturbations of the simulated robot and ground (quad.sim.disturbance), each off at its zero.

    The MPC's model (section robot) does not see them: they test how a Q copes with what it was
    not tuned for."""

    payload_kg: float = param("kg", 0.0, 50.0, "point mass added to the trunk body (0: off)")
    payload_offset_B_m: tuple[float, ...] = param("m", -0.5, 0.5, "payload position, trunk frame, from the "
                                                  "trunk origin", length=3)
    friction_coefficient: float = param("-", 0.0, 3.0, "sliding friction of the feet and floor "
                                        "(0: off, the MJCF's: 0.8 at the feet, which take priority)")
    push_impulse_Ns: float = param("N s", 0.0, 500.0, "horizontal impulse on the trunk (0: off)")
    push_time_s: float = param("s", 0.0, 120.0, "push start, from t = 0 (rounded to a control tick)")
    push_duration_s: float = param("s", 0.0, 1.0, "push window (rounded to whole ticks, at least one); "
                                   "force = impulse / window")
    push_direction_deg: float = param("deg", -360.0, 360.0, "push direction in the world xy plane, from +x "
                                      "toward +y (when push_random_direction is false)")
    push_random_direction: bool = param("-", doc="draw the direction ~ U[0, 360) deg from the rollout's seed")
    payload_at_s: float = param("s", 0.0, 120.0, "when the payload is put on, from t = 0 (0: from the start; "
                                "rounded to a control tick)")
    payload_off_s: float = param("s", 0.0, 120.0, "when it is taken off again (0: never; after payload_at_s)")


@dataclasses.dataclass(frozen=True)
class SimConfig:
    control_tick_s: float = param("s", 1e-4, 0.01, "controller period; must divide mpc.step_s")
    physics_steps_per_tick: int = param("-", 1, 20, "MuJoCo steps per control tick")
    settle_s: float = param("s", 0.0, 5.0, "standing time before t = 0 (not recorded)")
    fall_height_m: float = param("m", 0.0, 1.0, "a trunk below this height is a fall")
    fall_tilt_rad: float = param("rad", 0.05, 3.14, "|roll| or |pitch| above this is a fall")
    initial_joint_noise_rad: float = param("rad", 0.0, 0.2, "std of seeded noise on the initial joint angles")
    disturbance: DisturbanceConfig


@dataclasses.dataclass(frozen=True)
class GaitConfig:
    kind: Literal["trot", "pace", "bound", "stand"] = param("-", doc="named phase-offset pattern")
    cycle_segments: int = param("MPC steps", 2, 100, "length of one gait cycle")
    stance_segments: int = param("MPC steps", 1, 100, "stance duration of each foot per cycle")


@dataclasses.dataclass(frozen=True)
class SwingConfig:
    apex_height_m: float = param("m", 0.0, 0.3, "swing apex above the lift-off height")
    raibert_gain_s: float = param("s", 0.0, 0.5, "foothold feedback on (v - v_des)")
    foothold_max_offset_m: float = param("m", 0.0, 0.5, "clamp of the Raibert offset from the hip")
    kp_B_N_per_m: tuple[float, ...] = param("N/m", 0.0, 1e4, "Cartesian swing stiffness (trunk axes)", length=3)
    kd_B_Ns_per_m: tuple[float, ...] = param("N s/m", 0.0, 1e3, "Cartesian swing damping (trunk axes)", length=3)


@dataclasses.dataclass(frozen=True)
class WbicConfig:
    """Whole-body impulse control (quad.control.wbic; numpy reference quad.reference.wbic): task gains, QP, joint PD."""

    kp_orientation: float = param("1/s^2", 0.0, 1e4, "body orientation task stiffness")
    kd_orientation: float = param("1/s", 0.0, 1e3, "body orientation task damping")
    kp_position: float = param("1/s^2", 0.0, 1e4, "body (COM) position task stiffness")
    kd_position: float = param("1/s", 0.0, 1e3, "body (COM) position task damping")
    kp_swing: float = param("1/s^2", 0.0, 1e5, "swing-foot task stiffness")
    kd_swing: float = param("1/s", 0.0, 1e3, "swing-foot task damping")
    weight_floating_base: tuple[float, ...] = param(
        "-", 1e-6, 1e6, "relaxation QP weight on the floating-base acceleration change", length=6)
    weight_reaction_force: float = param("-", 1e-6, 1e6, "relaxation QP weight on the reaction-force change")
    kp_joint_Nm_per_rad: tuple[float, ...] = param("N m/rad", 0.0, 500.0, "joint PD (hip, thigh, calf)", length=3)
    kd_joint_Nms_per_rad: tuple[float, ...] = param("N m s/rad", 0.0, 50.0, "joint PD (hip, thigh, calf)",
                                                    length=3)
    pinv_damping: float = param("-", 0.0, 1.0, "damping of the (weighted) pseudo-inverses")
    max_qp_iterations: int = param("iterations", 1, 1000, "active-set iterations of the relaxation QP")


@dataclasses.dataclass(frozen=True)
class LoadEstimatorConfig:
    """The online payload estimate (quad.sim.load_estimate): the vertical force balance of the feet's
    contact forces against the trunk's vertical acceleration, averaged over whole gait cycles, low-passed."""

    window_cycles: int = param("cycles", 1, 20, "moving-average window, in gait cycles (rejects the gait's ripple)")
    tau_s: float = param("s", 0.0, 10.0, "first-order low-pass after the window (0: none)")


@dataclasses.dataclass(frozen=True)
class ControlConfig:
    stance: Literal["jtf", "wbic"] = param(
        "-", doc="ground-force controller: jtf = tau = J^T R^T f (eq. 14), wbic = whole-body impulse control")
    load_estimator: LoadEstimatorConfig


@dataclasses.dataclass(frozen=True)
class StanceConfig:
    """Gains of the ground-force controllers (the one in use is control.stance)."""

    kd_N_s_per_m: float = param("N s/m", 0.0, 1e3, "light Cartesian damping of stance-foot velocity (jtf)")
    wbic: WbicConfig


@dataclasses.dataclass(frozen=True)
class OsqpConfig:
    eps_abs: float = param("-", 1e-9, 1.0)
    eps_rel: float = param("-", 1e-9, 1.0)
    rho: float = param("-", 1e-6, 1e6, "initial ADMM step size (the QP is scaled to a unit Hessian diagonal)")
    max_iter: int = param("-", 1, 100000)
    adaptive_rho_interval: int = param("iterations", 1, 10000, "fixed (not time-based) so solves are deterministic")
    scaling: int = param("iterations", 0, 100, "OSQP's Ruiz scaling passes (0: the QP is pre-scaled here)")
    check_termination: int = param("iterations", 1, 1000, "how often OSQP checks convergence")


@dataclasses.dataclass(frozen=True)
class DaqpConfig:
    primal_tol: float = param("-", 1e-12, 1e-2, "DAQP's primal feasibility tolerance (scaled QP)")
    dual_tol: float = param("-", 1e-15, 1e-2, "DAQP's dual feasibility tolerance")
    iter_limit: int = param("iterations", 1, 100000, "active-set changes before a solve counts as failed")
    row_rounds: int = param("-", 0, 1000, "DAQP solves on a growing subset of the rows before all of them")


@dataclasses.dataclass(frozen=True)
class MpcConfig:
    horizon_steps: int = param("steps", 1, 100)
    step_s: float = param("s", 1e-3, 0.2)
    desired_height_m: float | None = param("m", 0.1, 0.6, "desired COM height (the MPC state p_z; null: the "
                                           "robot's standing COM height, quad.robot.srbd)")
    friction_coefficient: float = param("-", 0.05, 2.0, "friction pyramid slope")
    force_z_min_N: float = param("N", 0.0, 1000.0)
    force_z_max_N: float = param("N", 1.0, 2000.0)
    r_weight: float = param("1/N^2", 0.0, 1.0, "R = r_weight * I on the forces")
    position_error_clamp_m: float = param("m", 0.0, 10.0, "reference xy kept within this of the actual xy")
    qp_solver: Literal["daqp", "osqp"] = param("-", doc="QP solver of the MPC (quad/control/qp.py)")
    adapt_mass: bool = param("-", doc="the SRBD mass follows the online payload estimate (robot.mass_kg + "
                             "estimate, control.load_estimator) at every solve; false: robot.mass_kg")
    adapt_inertia: bool = param("-", doc="with adapt_mass: the SRBD inertia scaled by the same mass ratio")
    daqp: DaqpConfig
    osqp: OsqpConfig
    q_sets: dict[str, dict[str, float]] = param("-", 0.0, Q_MAX, "named Q diagonals keyed by state element")


@dataclasses.dataclass(frozen=True)
class RecordingConfig:
    """MCAP logging rates (in control ticks between logged steps)."""

    collection_every_ticks: int = param("ticks", 1, 10000, "collections: default one MPC step (13)")
    single_run_every_ticks: int = param("ticks", 1, 10000, "quad sim --mcap/--rrd: default every tick")
    foxglove_in_collections: bool = param("-", doc="write Foxglove transform/arrow channels in collection shards")


