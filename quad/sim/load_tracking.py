"""A rollout's load: the payload it carries at each tick, the online estimate of it, and what adapts to it.

:class:`LoadTracking` is the rollout loop's (quad.sim.rollout) bookkeeping of load adaptation:

- the true payload at every tick (sim.disturbance: from the start, or put on at payload_at_s and
  taken off at payload_off_s by the rollout's quad.sim.disturbance.PayloadSwitch);
- with ``estimate``, the online estimate (quad.sim.load_estimate.LoadEstimator, control.load_estimator)
  updated after every tick from what a robot measures: the feet's vertical contact force
  (quad.sim.foot_force) and the trunk COM's vertical acceleration (the finite difference of the
  observed v_z between ticks);
- at every MPC solve (:meth:`adapt`), the Q of a load schedule at (command, estimate) and, with
  mpc.adapt_mass, the SRBD mass robot.mass_kg + estimate, R scaled to match and, with
  mpc.adapt_inertia, the inertia by the same ratio (quad.control.mpc.ConvexMpc.set_mass; the COM
  shift is not estimated: the front
  and rear forces' split that would give it is what the pitch feedback moves all the time). The
  estimate is clamped at 0 (a robot that weighs less than its model is read as the model).
  ``oracle``: both follow the true payload instead (the perfect estimator, for comparison).

The estimate in the result is the one after each tick's measurement; the adaptation at a solve
uses the estimate after the tick before it (causal).
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from quad.config import STATE_NAMES, Params
from quad.control.locomotion import LocomotionController
from quad.robot.model import Robot
from quad.sim.disturbance import PayloadSwitch
from quad.sim.foot_force import foot_mask, vertical_foot_force_N
from quad.sim.load_estimate import LoadEstimator

VZ = STATE_NAMES.index("vz")


def estimator_of(params: Params, robot_mass_kg: float) -> LoadEstimator:
    """The LoadEstimator of control.load_estimator for a robot of robot_mass_kg (its whole MJCF mass)."""
    cfg = params.control.load_estimator
    cycle_ticks = params.gait.cycle_segments * params.ticks_per_mpc
    return LoadEstimator(robot_mass_kg=robot_mass_kg, window_ticks=cfg.window_cycles * cycle_ticks,
                         tau_s=cfg.tau_s, tick_s=params.sim.control_tick_s)


class LoadTracking:
    """Per rollout: true payload and estimate per tick (payload_kg, estimate_kg: (n_ticks,)), and the
    adaptation at each solve. ``estimates``: the estimate runs; ``adapts``: something follows it;
    ``switches``: the payload changes during the rollout. estimate None: when something adapts.
    A loop whose measurement is not the simulator's (quad.sim.sensed_rollout: the controller's own
    estimate) writes estimate_kg itself and calls :meth:`adapt` as this one does."""

    def __init__(self, params: Params, robot: Robot, data: mujoco.MjData, controller: LocomotionController,
                 payload: PayloadSwitch | None, n_ticks: int, *, estimate: bool | None,
                 schedule: Callable[[np.ndarray, float], np.ndarray] | None, oracle: bool):
        self.model, self.data, self.controller, self.schedule = robot.model, data, controller, schedule
        self.payload_kg = np.zeros(n_ticks) if payload is None else payload.payload_at(n_ticks)
        self.switches = payload is not None and bool(payload.event_ticks)
        self.adapt_mass, self.adapt_inertia = params.mpc.adapt_mass, params.mpc.adapt_inertia
        self.adapts = schedule is not None or self.adapt_mass
        if estimate is None:                   # by default: when something adapts to the load
            estimate = schedule is not None or self.adapt_mass
        self.oracle = oracle
        self.estimates = estimate or (self.adapts and not oracle)
        self.estimate_kg = np.zeros(n_ticks)
        self.model_mass_kg = float(controller.mpc.mass_kg)
        self.tick_s = params.sim.control_tick_s
        if self.estimates:
            own_mass = float(robot.model.body_subtreemass[0]) - (float(self.payload_kg[0]))
            self.estimator = estimator_of(params, own_mass)
            self.is_foot = foot_mask(robot)
            self.vz_last: float | None = None

    def measure(self, tick: int, vz_mps: float) -> None:
        """Update the estimate with this tick's measurement (after the controller's tick, before the step).
        Tick 0 has no measurement (no physics step has solved the contacts yet): the estimate stays 0."""
        accel = 0.0 if self.vz_last is None else (vz_mps - self.vz_last) / self.tick_s
        self.vz_last = vz_mps
        if tick == 0:
            return
        force = vertical_foot_force_N(self.model, self.data, self.is_foot)
        self.estimate_kg[tick] = self.estimator.update(force, accel)

    def load_at(self, tick: int) -> float:
        """What the adaptation follows at a solve at ``tick``: the estimate after the tick before, or the
        true payload (oracle), kg, at least 0."""
        if self.oracle:
            return float(self.payload_kg[tick])
        return max(0.0, float(self.estimate_kg[tick - 1])) if tick > 0 else 0.0

    def adapt(self, tick: int, command_xy: np.ndarray) -> None:
        """Before the solve at ``tick``: Q from the schedule, the SRBD mass from the load."""
        load_kg = self.load_at(tick)
        if self.schedule is not None:
            self.controller.set_q(self.schedule(command_xy, load_kg))
        if self.adapt_mass:
            self.controller.mpc.set_mass(self.model_mass_kg + load_kg, scale_inertia=self.adapt_inertia)
