"""Disturbances of the simulated robot (sim.disturbance): what the MPC's model does not see.

- payload: a point mass ``payload_kg`` at ``payload_offset_B_m`` (trunk frame) added to the trunk
  body of the MuJoCo model: its mass, COM and inertia (the parallel-axis sum, re-diagonalised);
  from the start, or put on at ``payload_at_s`` and taken off at ``payload_off_s`` while walking
  (:class:`PayloadSwitch`, driven by the rollout loop at those ticks);
- friction: the sliding friction of the foot geoms and the floor set to ``friction_coefficient``
  (the feet have contact priority, so theirs is the one MuJoCo uses);
- push: a horizontal force on the trunk body (``xfrc_applied``, at its COM) over a window of
  whole control ticks from ``push_time_s``, of size impulse / window, so that the impulse given
  is ``push_impulse_Ns`` exactly; its direction is ``push_direction_deg`` or, with
  ``push_random_direction``, drawn from the rollout's seed (paired: every method pushed alike).

Each is off at zero (the default): the model is then left as compiled and no force is applied,
so a rollout gives the same bytes as without this module.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from quad.config.controller import DisturbanceConfig
from quad.robot.model import Robot

if TYPE_CHECKING:
    from quad.config import Params

PUSH_STREAM = 7
"""SeedSequence stream of the push direction (apart from the initial-state noise's)."""


@dataclasses.dataclass(frozen=True)
class Push:
    """A force force_W_N (3,) on the trunk COM from tick start_tick for n_ticks control ticks."""

    start_tick: int
    n_ticks: int
    force_W_N: np.ndarray

    @property
    def end_tick(self) -> int:
        return self.start_tick + self.n_ticks

    @property
    def event_ticks(self) -> tuple[int, int]:
        """The ticks at which :func:`apply_push` sets and clears the force."""
        return self.start_tick, self.end_tick


def is_off(cfg: DisturbanceConfig) -> bool:
    """True when no disturbance is on (the model and the loop are left alone)."""
    return cfg.payload_kg == 0 and cfg.friction_coefficient == 0 and cfg.push_impulse_Ns == 0


def edit_model(robot: Robot, cfg: DisturbanceConfig) -> None:
    """Apply the payload (when it is on from the start) and friction of ``cfg`` to ``robot.model`` in
    place (a no-op when off)."""
    model = robot.model
    if cfg.payload_kg > 0 and cfg.payload_at_s == 0:
        add_point_mass(model, robot.base_body, cfg.payload_kg, np.asarray(cfg.payload_offset_B_m, dtype=float))
    if cfg.friction_coefficient > 0:
        for geom in (*robot.foot_geom.tolist(), robot.floor_geom):
            model.geom_friction[geom, 0] = cfg.friction_coefficient


def add_point_mass(model: mujoco.MjModel, body: int, mass_kg: float, p_B_m: np.ndarray) -> None:
    """Add a point mass at p_B_m (3,) (body frame) to ``body``: mass, COM (body_ipos), principal
    inertia and its frame (body_inertia, body_iquat); then the model's derived constants."""
    m0 = float(model.body_mass[body])
    c0 = model.body_ipos[body].copy()
    R0 = np.empty(9)
    mujoco.mju_quat2Mat(R0, model.body_iquat[body])
    I0 = R0.reshape(3, 3) @ np.diag(model.body_inertia[body]) @ R0.reshape(3, 3).T   # about c0, body axes
    m = m0 + mass_kg
    c = (m0 * c0 + mass_kg * p_B_m) / m
    inertia = I0 + _parallel_axis(m0, c0 - c) + _parallel_axis(mass_kg, p_B_m - c)
    eigval, eigvec = np.linalg.eigh(inertia)
    if np.linalg.det(eigvec) < 0:
        eigvec[:, 0] = -eigvec[:, 0]
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, eigvec.ravel())
    model.body_mass[body] = m
    model.body_ipos[body] = c
    model.body_inertia[body] = eigval
    model.body_iquat[body] = quat
    mujoco.mj_setConst(model, mujoco.MjData(model))


@dataclasses.dataclass(frozen=True)
class PayloadSwitch:
    """Puts the payload of sim.disturbance on and takes it off at whole control ticks of a rollout.

    on_tick: the tick it is put on (0: it is on from the start, edit_model's); off_tick: the tick it is
    taken off, or None. The trunk's own inertial figures (body_mass, body_ipos, body_inertia,
    body_iquat before any payload) are kept, so that taking it off restores them exactly."""

    body: int
    payload_kg: float
    offset_B_m: np.ndarray
    on_tick: int
    off_tick: int | None
    own_inertial: tuple[float, np.ndarray, np.ndarray, np.ndarray]

    @classmethod
    def plan(cls, robot: Robot, cfg: DisturbanceConfig, *, tick_s: float) -> PayloadSwitch | None:
        """The switch of a rollout of ``robot`` (its model not yet edited), or None (no payload)."""
        if cfg.payload_kg == 0:
            return None
        m, b = robot.model, robot.base_body
        own = (float(m.body_mass[b]), m.body_ipos[b].copy(), m.body_inertia[b].copy(), m.body_iquat[b].copy())
        off = round(cfg.payload_off_s / tick_s) if cfg.payload_off_s > 0 else None
        return cls(b, float(cfg.payload_kg), np.asarray(cfg.payload_offset_B_m, dtype=float),
                   round(cfg.payload_at_s / tick_s), off, own)

    def payload_at(self, n_ticks: int) -> np.ndarray:
        """(n_ticks,) the payload carried at each tick, kg."""
        carried = np.zeros(n_ticks)
        carried[self.on_tick:self.off_tick] = self.payload_kg
        return carried

    @property
    def event_ticks(self) -> tuple[int, ...]:
        """The ticks at which :meth:`switch` edits the model (none: the payload is on throughout)."""
        return tuple(t for t in (self.on_tick if self.on_tick > 0 else None, self.off_tick) if t is not None)

    def switch(self, model: mujoco.MjModel, tick: int) -> None:
        """At on_tick (when it is not 0) put the payload on; at off_tick take it off; else nothing."""
        if tick == self.on_tick and tick > 0:
            add_point_mass(model, self.body, self.payload_kg, self.offset_B_m)
        elif tick == self.off_tick:
            mass, ipos, inertia, iquat = self.own_inertial
            model.body_mass[self.body], model.body_ipos[self.body] = mass, ipos
            model.body_inertia[self.body], model.body_iquat[self.body] = inertia, iquat
            mujoco.mj_setConst(model, mujoco.MjData(model))


def _parallel_axis(mass_kg: float, d_m: np.ndarray) -> np.ndarray:
    return mass_kg * (float(d_m @ d_m) * np.eye(3) - np.outer(d_m, d_m))


def push_direction_rad(cfg: DisturbanceConfig, seed: int) -> float:
    """The push direction in the world xy plane (rad from +x toward +y)."""
    if cfg.push_random_direction:
        rng = np.random.default_rng(np.random.SeedSequence([seed, PUSH_STREAM]))
        return float(rng.uniform(0.0, 2.0 * math.pi))
    return math.radians(cfg.push_direction_deg)


def plan_push(cfg: DisturbanceConfig, *, seed: int, tick_s: float, n_ticks: int) -> Push | None:
    """The push of a rollout of n_ticks control ticks of tick_s, or None (off, or after the end)."""
    if cfg.push_impulse_Ns == 0:
        return None
    start = round(cfg.push_time_s / tick_s)
    if start >= n_ticks:
        return None
    window = max(1, round(cfg.push_duration_s / tick_s))
    angle = push_direction_rad(cfg, seed)
    force = cfg.push_impulse_Ns / (window * tick_s)
    return Push(start, window, np.array([force * math.cos(angle), force * math.sin(angle), 0.0]))


def apply_push(push: Push, data: mujoco.MjData, body: int, tick: int) -> None:
    """Set (at the push's first tick) or clear (at its end) the force on ``body`` in data.xfrc_applied
    (the rollout calls it only when plan_push planned one)."""
    if tick == push.start_tick:
        data.xfrc_applied[body, :3] = push.force_W_N
    elif tick == push.end_tick:
        data.xfrc_applied[body, :3] = 0.0


def with_disturbance(params: Params, **fields) -> Params:
    """params with some sim.disturbance fields replaced."""
    d = dataclasses.replace(params.sim.disturbance, **fields)
    return dataclasses.replace(params, sim=dataclasses.replace(params.sim, disturbance=d))
