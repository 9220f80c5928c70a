"""Seeded draws of a rollout's Q and command (§IV-A of the paper).

Rollout i draws from its own generator seeded by (seed, i), so what it gets does
not depend on sharding, worker count or order.
"""

from __future__ import annotations

import numpy as np


def draw_q_and_command(*, seed: int, index: int, q_range: tuple[float, float], vx_range: tuple[float, float],
                       vy_range: tuple[float, float]) -> tuple[np.ndarray, tuple[float, float]]:
    """Q diagonal (12,) ~ U[q_range] and command (vx, vy) ~ U[vx_range] x U[vy_range]."""
    rng = np.random.default_rng([seed, index])
    q = rng.uniform(q_range[0], q_range[1], size=12)
    vx = float(rng.uniform(*vx_range))
    vy = float(rng.uniform(*vy_range))
    return q, (vx, vy)


def derive_seed(*keys: int) -> int:
    """A simulator seed (uint32) from integer keys, e.g. (collect.seed, rollout id)."""
    return int(np.random.SeedSequence([int(k) for k in keys]).generate_state(1)[0])
