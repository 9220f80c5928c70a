"""Disturbances of the simulated robot (sim.disturbance): what the MPC's model does not see.

- payload: a point mass ``payload_kg`` at ``payload_offset_B_m`` (trunk frame) added to the trunk
  body of the MuJoCo model: its mass, COM and inertia (the parallel-axis sum, re-diagonalised);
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


def is_off(cfg: DisturbanceConfig) -> bool:
    """True when no disturbance is on (the model and the loop are left alone)."""
    return cfg.payload_kg == 0 and cfg.friction_coefficient == 0 and cfg.push_impulse_Ns == 0


def edit_model(robot: Robot, cfg: DisturbanceConfig) -> None:
    """Apply the payload and friction of ``cfg`` to ``robot.model`` in place (a no-op when off)."""
    model = robot.model
    if cfg.payload_kg > 0:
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
