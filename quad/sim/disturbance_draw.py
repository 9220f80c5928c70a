"""A rollout's disturbance drawn from the robust study's distribution (robust.disturbances).

:func:`draw_disturbance` turns (seed, rollout id) into a :class:`DisturbanceDraw` with its own
SeedSequence stream (DRAW_STREAM, apart from the Q and command draw and the simulator's noise), so
a rollout's draw does not depend on sharding, workers or order, and adding a kind later leaves the
others' streams alone (each kind draws from a child of the rollout's sequence). A kind that is
off in a rollout leaves its fields at zero, which quad.sim.disturbance reads as "off".

The draw travels with the rollout's job (quad.store.rollout_jobs.RolloutJob.disturbance): it is
recorded in the shard's MCAP metadata and, as the columns of :data:`DRAW_COLUMNS`, in the index
and the dataset.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from quad.sim.disturbance import with_disturbance

if TYPE_CHECKING:
    from quad.config import Params
    from quad.config.robust import DisturbanceDistributionConfig, PayloadDrawConfig

DRAW_STREAM = 11
"""SeedSequence stream of the disturbance draw, after (seed, rollout id)."""

KINDS = ("payload", "friction", "push")


@dataclasses.dataclass(frozen=True)
class DisturbanceDraw:
    """One rollout's disturbance; each kind off at zero (payload_kg, friction_coefficient, push_impulse_Ns).

    payload_offset_B_m (3,): trunk frame from the trunk origin; push_direction_deg: world xy from +x
    toward +y; push_time_s from t = 0; push_duration_s: the window the impulse is spread over."""

    payload_kg: float = 0.0
    payload_offset_B_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    friction_coefficient: float = 0.0
    push_impulse_Ns: float = 0.0
    push_time_s: float = 0.0
    push_duration_s: float = 0.0
    push_direction_deg: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "payload_offset_B_m", tuple(float(v) for v in self.payload_offset_B_m))
        values = [getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "payload_offset_B_m"]
        if len(self.payload_offset_B_m) != 3 or not np.all(np.isfinite([*values, *self.payload_offset_B_m])):
            raise ValueError(f"a disturbance draw must be finite with a 3-vector offset, got {self}")
        if self.payload_kg < 0 or self.friction_coefficient < 0 or self.push_impulse_Ns < 0:
            raise ValueError(f"a disturbance draw has no negative mass, friction or impulse, got {self}")

    def applied(self, params: Params) -> Params:
        """params with sim.disturbance set to this draw (the push in its drawn direction)."""
        return with_disturbance(params, payload_kg=self.payload_kg, payload_offset_B_m=self.payload_offset_B_m,
                                friction_coefficient=self.friction_coefficient, push_impulse_Ns=self.push_impulse_Ns,
                                push_time_s=self.push_time_s, push_duration_s=self.push_duration_s,
                                push_direction_deg=self.push_direction_deg, push_random_direction=False)

    def columns(self) -> dict[str, float]:
        """The draw as the flat columns of DRAW_COLUMNS (index and dataset)."""
        x, y, z = self.payload_offset_B_m
        return {"payload_kg": self.payload_kg, "payload_x_B_m": x, "payload_y_B_m": y, "payload_z_B_m": z,
                "friction_coefficient": self.friction_coefficient, "push_impulse_Ns": self.push_impulse_Ns,
                "push_time_s": self.push_time_s, "push_duration_s": self.push_duration_s,
                "push_direction_deg": self.push_direction_deg}

    @classmethod
    def from_record(cls, record: dict) -> DisturbanceDraw:
        """The draw from its metadata record (dataclasses.asdict of a draw, read back from JSON)."""
        names = {f.name for f in dataclasses.fields(cls)}
        if not isinstance(record, dict) or set(record) != names:
            raise KeyError(f"a disturbance record must have exactly the fields {sorted(names)}, got {record!r}")
        return cls(**record)


DRAW_COLUMNS: tuple[str, ...] = tuple(DisturbanceDraw().columns())


def draw_disturbance(dist: DisturbanceDistributionConfig, *, seed: int, rollout_id: int) -> DisturbanceDraw:
    """Rollout ``rollout_id``'s draw from ``dist`` under ``seed`` (module docstring)."""
    payload_rng, friction_rng, push_rng = (
        np.random.default_rng(child) for child in
        np.random.SeedSequence([int(seed), int(rollout_id), DRAW_STREAM]).spawn(len(KINDS)))
    fields: dict = {}
    p = dist.payload
    if payload_rng.uniform() < p.probability:       # the coin, then the figures: each kind its own stream
        mass, offset = payload_rng.uniform(*p.mass_kg), payload_rng.uniform(p.offset_lo_B_m, p.offset_hi_B_m)
        fields.update(payload_kg=float(mass), payload_offset_B_m=tuple(offset.tolist()))
    f = dist.friction
    if friction_rng.uniform() < f.probability:
        fields.update(friction_coefficient=float(friction_rng.uniform(*f.coefficient)))
    u = dist.push
    if push_rng.uniform() < u.probability:
        impulse, start, angle = push_rng.uniform(*u.impulse_Ns), push_rng.uniform(*u.time_s), push_rng.uniform(0, 360)
        fields.update(push_impulse_Ns=float(impulse), push_time_s=float(start), push_duration_s=u.duration_s,
                      push_direction_deg=float(angle))
    return DisturbanceDraw(**fields)


def payload_offset_in_box_B_m(box: PayloadDrawConfig, key: list[int]) -> tuple[float, float, float]:
    """A payload offset (trunk frame, m) uniform in ``box`` (offset_lo_B_m .. offset_hi_B_m), drawn from
    SeedSequence(key): the per-seed offsets of the validations and of adaptive_tune."""
    rng = np.random.default_rng(np.random.SeedSequence(key))
    return tuple(rng.uniform(box.offset_lo_B_m, box.offset_hi_B_m).tolist())
