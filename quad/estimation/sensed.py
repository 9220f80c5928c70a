"""The controller behind the sensor boundary: LowState records (quad.estimation.low_state) in, joint
torques out. It holds the state estimator (quad.estimation.kalman), its own model of the robot
(quad.estimation.controller_model) and the locomotion controller (quad.control.locomotion), and
nothing of a simulator: the same object runs on the simulator's sensor models (quad.sim.sensors)
and on a robot's records.

Each tick, from a record taken at record tick k:

1. orientation R_WB from the IMU's quaternion, angular rate from its gyroscope;
2. the feet relative to the base from leg kinematics (the controller's model at the base origin):
   the foot centres' positions r_W and the velocities dr_W of their lowest points (a rolling foot
   holds that point still), world axes;
3. each foot's trust: the gait's schedule at tick k, ramped at the ends of a stance
   (estimation.contact_ramp); with ``schedule_and_force`` 0 where the foot sensor reads at most
   estimation.contact_force_N;
4. the filter's step (IMU acceleration, then the feet), giving base position and velocity;
5. the controller's model at that state: the observation the MPC and the WBIC read (mass matrix,
   bias forces, Jacobians from the estimate);
6. the locomotion controller's tick on it.
"""

from __future__ import annotations

import numpy as np

from quad.config import Params
from quad.control.locomotion import BoundTick, LocomotionController, TickBuffers
from quad.control.types import Observation
from quad.estimation import kalman
from quad.estimation.controller_model import ControllerModel
from quad.estimation.low_state import quat_to_matrix
from quad.sim.load_estimate import LoadEstimator


class SensedController:
    """The locomotion controller fed by the state estimator. ``start(record)`` once (the robot at
    rest on its feet), then ``tick(record, tick)`` every control tick; ``estimate`` is the filter's
    (1,) FILTER record (x: base position, velocity, feet). ``measure_load`` keeps the payload
    estimate of load adaptation from the same records (the robot's own mass from the controller's
    model)."""

    def __init__(self, params: Params, *, q_diag: np.ndarray):
        self.params = params
        self.cfg = params.estimation
        self.model = ControllerModel(params)
        self.controller = LocomotionController(params, q_diag=q_diag, robot=self.model.robot)
        self.gait = self.controller.gait
        self.tick_s = params.sim.control_tick_s
        self.noise = kalman.noise_record(self.cfg, self.tick_s)
        self.foot_height_m = self.cfg.stance_foot_height_m
        self.buf = TickBuffers.empty(self.model.model.nv)
        self.v_cmd_W = np.zeros(3)
        self.estimate: np.ndarray | None = None
        self.last_record_tick = -1
        self.bound: BoundTick | None = None
        self.trust = np.ones(4)
        self.R_WB = np.eye(3)                  # the orientation of the record the filter took last
        cfg = params.control.load_estimator
        self.own_mass_kg = float(self.model.model.body_subtreemass[0])    # the whole robot (its own file)
        self.load = LoadEstimator(robot_mass_kg=self.own_mass_kg,
                                  window_ticks=cfg.window_cycles * self.gait.cycle_ticks, tau_s=cfg.tau_s,
                                  tick_s=self.tick_s)

    def measure_load(self, record: np.ndarray) -> float:
        """Update the payload estimate (quad.sim.load_estimate, control.load_estimator) from the record
        the filter took last (:meth:`estimate_state`): the foot sensors' sum and the trunk's vertical
        acceleration from the IMU (R_WB a_B + g, z). Returns the estimate, kg."""
        r = record[0]
        a_W = self.R_WB @ r["imu_accelerometer_mps2"] + self.model.gravity_W
        return self.load.update(float(np.sum(r["foot_force_N"])), float(a_W[2]))

    def start(self, record: np.ndarray) -> Observation:
        """Start the filter from a record of the robot at rest on all four feet: the base above its
        feet (x = y = 0 where it stands), at rest; reset the controller from that estimate."""
        r = record[0]
        rel = self._relative_feet(r)
        z = self.foot_height_m - float(np.mean(rel.p_foot_W[:, 2]))
        p_base = np.array([0.0, 0.0, z])
        feet = rel.p_foot_W + p_base
        self.estimate = kalman.initial_filter(p_base, np.zeros(3), feet, self.cfg)
        self.last_record_tick = int(r["tick"])
        obs = self._observe(r)
        self.controller.reset(obs)
        self.bound = self.controller.bind(obs, self.buf, self.v_cmd_W)
        return obs

    def trusted_feet(self, r: np.void) -> np.ndarray:
        """(4,) each foot's trust in [0, 1] at the record's tick: 0 in swing; in stance 1, ramped
        from 0 over the first and to 0 over the last estimation.contact_ramp of it (a foot touching
        down early or lifting late moves); 0 also where schedule_and_force finds no force."""
        gait, tick = self.gait, int(r["tick"])
        since = gait.ticks_since_touchdown(tick)
        stance = since < gait.stance_ticks
        ramp = self.cfg.contact_ramp * gait.stance_ticks
        if gait.swing_ticks == 0 or ramp == 0:
            trust = stance.astype(float)
        else:
            edge = np.minimum(since + 0.5, gait.stance_ticks - since - 0.5)   # tick centres: symmetric ramps
            trust = np.where(stance, np.clip(edge / ramp, 0.0, 1.0), 0.0)
        if self.cfg.contact == "schedule_and_force":
            trust *= r["foot_force_N"] > self.cfg.contact_force_N
        return trust

    def is_new(self, record: np.ndarray) -> bool:
        """Whether ``record`` is later than the last one the filter took (a delayed stream repeats its
        first record until the first delayed one arrives; a record is fused once)."""
        return int(record[0]["tick"]) > self.last_record_tick

    def estimate_state(self, record: np.ndarray) -> Observation:
        """Run the filter on ``record`` (if it is new: :meth:`is_new`) and refill the controller's
        observation from the estimate."""
        r = record[0]
        if not self.is_new(record):
            return self._observe(r)
        self.last_record_tick = int(r["tick"])
        rel = self._relative_feet(r)
        self.trust = self.trusted_feet(r)
        self.R_WB = quat_to_matrix(r["imu_quaternion"])
        kalman.filter_step(self.estimate, self.R_WB, r["imu_accelerometer_mps2"],
                           self.model.gravity_W, rel.p_foot_W.copy(), self.model.contact_point_velocity(), self.trust,
                           self.tick_s, self.foot_height_m, self.noise)
        return self._observe(r)

    def tick(self, record: np.ndarray, tick: int, v_cmd_xy: np.ndarray) -> np.ndarray:
        """Joint torques (12,) (a view of the controller's buffer, valid until the next tick) for
        control tick ``tick`` from ``record``, with the command v_cmd_xy (2,) m/s, world frame; the
        MPC is solved when tick is a multiple of ticks_per_mpc (set its Q before, set_q)."""
        self.estimate_state(record)
        self.v_cmd_W[0], self.v_cmd_W[1] = v_cmd_xy[0], v_cmd_xy[1]
        self.bound(tick)
        return self.buf.tau_Nm

    def _relative_feet(self, r: np.void) -> Observation:
        self.model.set_state(p_base_W=np.zeros(3), quat_WB=r["imu_quaternion"], v_base_W=np.zeros(3),
                             w_B=r["imu_gyroscope_radps"], q=r["q_rad"], dq=r["dq_radps"])
        return self.model.kinematics()

    def _observe(self, r: np.void) -> Observation:
        x = self.estimate[0]["x"]
        self.model.set_state(p_base_W=x[0:3], quat_WB=r["imu_quaternion"], v_base_W=x[3:6],
                             w_B=r["imu_gyroscope_radps"], q=r["q_rad"], dq=r["dq_radps"])
        return self.model.observe()
