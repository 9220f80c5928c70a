"""The study's column names, in the order of eq. 6 (quad.config.STATE_NAMES), and the desired state.

One home for the names that the rollouts index, the dataset, the surrogate's inputs and outputs and
every Q table share: ``q_<x>`` is the MPC's state weight Q_ii of element x, ``d_<x>`` the desired
state, ``e_<x>`` the tracking-error norm of x over a rollout (quad.metrics), ``e_composite`` the
composite norm of Tables III/V.
"""

from __future__ import annotations

import numpy as np

from quad.config import STATE_NAMES, Params

Q_COLUMNS = tuple(f"q_{name}" for name in STATE_NAMES)
DESIRED_COLUMNS = tuple(f"d_{name}" for name in STATE_NAMES)
NORM_COLUMNS = (*(f"e_{name}" for name in STATE_NAMES), "e_composite")
INPUT_COLUMNS = (*Q_COLUMNS, *DESIRED_COLUMNS)
"""The surrogate's inputs (24,): Q diagonal, then the desired state."""


def desired_state(params: Params, vx: float, vy: float) -> np.ndarray:
    """The desired body state (12,) of eq. 6 for a constant command (vx, vy), at the start."""
    x = np.zeros(12)
    x[STATE_NAMES.index("pz")] = params.mpc.desired_height_m
    x[STATE_NAMES.index("vx")] = vx
    x[STATE_NAMES.index("vy")] = vy
    return x
