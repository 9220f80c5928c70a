"""The robust study's surrogate: (Q, command, disturbance) -> 13 error norms and the probability of a fall.

Inputs (22, :data:`ROBUST_INPUTS`): the 12 Q weights (fed as log Q, like the nominal network), the
commanded ``d_vx``, ``d_vy`` (the only desired-state elements that vary) and the disturbance as 8
features (:func:`disturbance_features`): the payload's mass and offset, the friction the feet really
have (the MJCF's when the draw leaves it alone, so that "off" is not a jump to 0), the push as a
world-frame impulse (x, y) and its start time.

Outputs (14, :data:`ROBUST_OUTPUTS`): the 12 norms and the composite of a rollout that walked, as
their natural logs scaled to [0, 1] by the training split's walked rollouts (under disturbances the
norms have heavy tails, a push or a payload multiplying an error several times, so a linear scaling
would press most rollouts into a sliver of the sigmoid's range), and ``p_fall``: the last unit of the same
final layer (one linear head on the shared hidden layers) through the same sigmoid, trained on the
fall label with a cross-entropy loss (quad.study.robust_train). The norms of a fallen rollout never
enter the norm loss, so the norm outputs are "the errors if it walks", and ``p_fall`` says how
likely it is not to. The file is the nominal network's format (quad.surrogate.network) with these
columns in its header.
"""

from __future__ import annotations

import numpy as np
import polars as pl
import torch

from quad.columns import NORM_COLUMNS, Q_COLUMNS
from quad.config import Params
from quad.robot.mjcf import load_robot
from quad.surrogate.network import Surrogate

COMMAND_COLUMNS = ("d_vx", "d_vy")
DISTURBANCE_FEATURES = ("payload_kg", "payload_x_B_m", "payload_y_B_m", "payload_z_B_m", "friction_feet",
                        "push_x_Ns", "push_y_Ns", "push_time_s")
ROBUST_INPUTS = (*Q_COLUMNS, *COMMAND_COLUMNS, *DISTURBANCE_FEATURES)
FALL_COLUMN = "p_fall"
ROBUST_OUTPUTS = (*NORM_COLUMNS, FALL_COLUMN)


def nominal_foot_friction(params: Params) -> float:
    """The sliding friction of the robot's feet in its MJCF (what a draw that leaves friction alone has)."""
    robot = load_robot(params.robot.model, params.robot.names)
    return float(robot.model.geom_friction[robot.layout.foot_geom[0], 0])


def disturbance_features(draws: pl.DataFrame, nominal_friction: float) -> np.ndarray:
    """(N, 8) features of DISTURBANCE_FEATURES from a frame with the draw columns
    (quad.sim.disturbance_draw.DRAW_COLUMNS); nominal_friction: the feet's MJCF friction."""
    mu = draws["friction_coefficient"].to_numpy()
    angle = np.radians(draws["push_direction_deg"].to_numpy())
    impulse = draws["push_impulse_Ns"].to_numpy()
    return np.column_stack([
        draws["payload_kg"].to_numpy(), draws["payload_x_B_m"].to_numpy(), draws["payload_y_B_m"].to_numpy(),
        draws["payload_z_B_m"].to_numpy(), np.where(mu > 0, mu, nominal_friction),
        impulse * np.cos(angle), impulse * np.sin(angle), np.where(impulse > 0, draws["push_time_s"].to_numpy(), 0.0),
    ]).astype(float)


def robust_inputs(frame: pl.DataFrame, nominal_friction: float) -> np.ndarray:
    """(N, 22) network inputs of a robust dataset frame (Q, command, draw columns)."""
    return np.column_stack([frame.select(*Q_COLUMNS, *COMMAND_COLUMNS).to_numpy().astype(float),
                            disturbance_features(frame, nominal_friction)])


LOG_FLOOR = 1e-6
"""Norms are floored here before their log is taken (a norm of exactly 0 has no log)."""


class RobustSurrogate(Surrogate):
    """The nominal Surrogate's network and file, with the robust columns: predict(inputs (N, 22)) ->
    (N, 14) = 13 norms in their units and p_fall in [0, 1]. The normalisation's target_min and
    target_scale are those of the log norms (and 0, 1 for p_fall)."""

    INPUTS = ROBUST_INPUTS
    OUTPUTS = ROBUST_OUTPUTS

    def unscale(self, scaled: torch.Tensor) -> torch.Tensor:
        """Scaled outputs (..., 14) -> norms in their units (exp of the unscaled logs) and p_fall."""
        out = scaled * self._scale + self._min
        return torch.cat([torch.exp(out[..., :-1]), out[..., -1:]], dim=-1)

    def scale(self, norms: np.ndarray) -> np.ndarray:
        """Norms (..., 13) in their units -> the scaled log norms the network is trained on."""
        logs = np.log(np.maximum(np.asarray(norms, dtype=float), LOG_FLOOR))
        return (logs - self.norm.target_min[:-1]) / self.norm.target_scale[:-1]
