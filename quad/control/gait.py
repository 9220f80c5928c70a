"""Periodic gaits as closed-form functions of time.

Time is counted in control ticks; an MPC segment is ``ticks_per_segment``
ticks; a cycle is ``cycle_segments`` segments. Foot i is in stance during the
``stance_segments`` segments that follow its offset. Everything is integer
arithmetic, so the contact table over any horizon is computed, never predicted
by stepping a state machine, and is exact at every tick.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import vectorize

from quad.config import GaitConfig

OFFSETS_OF_CYCLE: dict[str, tuple[float, float, float, float]] = {
    # Fraction of the cycle at which each leg (FL, FR, RL, RR) touches down.
    "trot": (0.0, 0.5, 0.5, 0.0),   # diagonal pairs
    "pace": (0.0, 0.5, 0.0, 0.5),   # lateral pairs
    "bound": (0.0, 0.0, 0.5, 0.5),  # front pair, then rear pair
    "stand": (0.0, 0.0, 0.0, 0.0),
}


@vectorize(["int64(int64, int64, int64)"], cache=True)
def phase_ticks(tick, offset_tick, cycle_ticks):
    """The gait phase of a foot: ticks since its latest touchdown at or before ``tick``, for a foot
    touching down at ``offset_tick`` of every ``cycle_ticks`` cycle (a numba ufunc: the compiled
    tick calls it on scalars, :class:`Gait` on arrays). The foot is in stance while it is below
    the stance ticks."""
    return (tick - offset_tick) % cycle_ticks


@dataclasses.dataclass(frozen=True)
class Gait:
    """A gait in MPC segments. offsets_seg (4,) int; for "stand" every foot is always in stance."""

    cycle_segments: int
    stance_segments: int
    offsets_seg: tuple[int, int, int, int]
    ticks_per_segment: int

    @classmethod
    def from_config(cls, cfg: GaitConfig, ticks_per_segment: int) -> Gait:
        stance = cfg.cycle_segments if cfg.kind == "stand" else cfg.stance_segments
        offsets = tuple(round(f * cfg.cycle_segments) % cfg.cycle_segments for f in OFFSETS_OF_CYCLE[cfg.kind])
        return cls(cfg.cycle_segments, stance, offsets, ticks_per_segment)

    @property
    def cycle_ticks(self) -> int:
        return self.cycle_segments * self.ticks_per_segment

    @property
    def stance_ticks(self) -> int:
        return self.stance_segments * self.ticks_per_segment

    @property
    def swing_ticks(self) -> int:
        return self.cycle_ticks - self.stance_ticks

    def __post_init__(self) -> None:
        object.__setattr__(self, "_offset_ticks",
                           np.asarray(self.offsets_seg, dtype=np.int64) * self.ticks_per_segment)

    @property
    def offset_ticks(self) -> np.ndarray:
        """Tick of each foot's touchdown within the cycle (4,) int64 (a copy)."""
        return self._offset_ticks.copy()

    def _phase_ticks(self, tick: int | np.ndarray) -> np.ndarray:
        """Ticks since each foot's last touchdown, modulo the cycle: (..., 4) int."""
        return phase_ticks(np.asarray(tick, dtype=np.int64)[..., None], self._offset_ticks, self.cycle_ticks)

    def contact(self, tick: int | np.ndarray) -> np.ndarray:
        """Planned stance flags at a tick (or ticks (k,)): (4,) or (k, 4) bool."""
        return self._phase_ticks(tick) < self.stance_ticks

    def horizon_contacts(self, tick: int, n_steps: int) -> np.ndarray:
        """Contact table (n_steps, 4) bool for MPC steps starting at ``tick``."""
        ticks = tick + self.ticks_per_segment * np.arange(n_steps)
        return self.contact(ticks)

    def swing_progress(self, tick: int) -> np.ndarray:
        """Fraction of the swing done (4,) in [0, 1); 0 for stance feet."""
        return self.swing_progress_from(self._phase_ticks(tick))

    def swing_progress_from(self, since_touchdown: np.ndarray) -> np.ndarray:
        """:meth:`swing_progress` from :meth:`ticks_since_touchdown` already computed this tick."""
        if self.swing_ticks == 0:
            return np.zeros(4)
        return np.maximum(since_touchdown - self.stance_ticks, 0) / self.swing_ticks

    def ticks_to_touchdown(self, tick: int | np.ndarray) -> np.ndarray:
        """Ticks until each foot's next touchdown (..., 4); 0 for a foot touching down now."""
        return (-self._phase_ticks(tick)) % self.cycle_ticks

    def ticks_since_touchdown(self, tick: int | np.ndarray) -> np.ndarray:
        """Ticks since each foot's latest touchdown at or before ``tick`` (..., 4)."""
        return self._phase_ticks(tick)
