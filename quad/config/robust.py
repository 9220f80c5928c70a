"""The params section of the robust study (``robust``): the distribution of disturbances that its
rollouts draw from, and its collection.

Each kind of disturbance (payload, friction, push) is on in a rollout with its ``probability`` and
then draws its figures uniformly from its ranges (a range [lo, hi] with lo == hi is a fixed value);
the kinds draw independently, so a rollout may carry a payload on a slippery floor and be pushed.
quad.sim.disturbance_draw turns a rollout's seed into its draw. The nominal study (sections collect
to refine) never reads this section.
"""

from __future__ import annotations

import dataclasses

from quad.config.fields import param


@dataclasses.dataclass(frozen=True)
class PayloadDrawConfig:
    """A point mass on the trunk (quad.sim.disturbance.add_point_mass) at a uniform offset in a box."""

    probability: float = param("-", 0.0, 1.0, "share of rollouts that carry a payload")
    mass_kg: tuple[float, ...] = param("kg", 0.0, 50.0, "payload ~ U[lo, hi]", length=2)
    offset_lo_B_m: tuple[float, ...] = param("m", -0.5, 0.5, "lower corner of the offset box (trunk frame, from "
                                             "the trunk origin)", length=3)
    offset_hi_B_m: tuple[float, ...] = param("m", -0.5, 0.5, "upper corner of the offset box", length=3)


@dataclasses.dataclass(frozen=True)
class FrictionDrawConfig:
    """The sliding friction of the feet and the floor (quad.sim.disturbance.edit_model)."""

    probability: float = param("-", 0.0, 1.0, "share of rollouts on another friction than the MJCF's")
    coefficient: tuple[float, ...] = param("-", 0.01, 3.0, "friction ~ U[lo, hi] (0 is no floor: refused)", length=2)


@dataclasses.dataclass(frozen=True)
class PushDrawConfig:
    """A horizontal impulse on the trunk (quad.sim.disturbance.plan_push), direction ~ U[0, 360) deg."""

    probability: float = param("-", 0.0, 1.0, "share of rollouts that are pushed")
    impulse_Ns: tuple[float, ...] = param("N s", 0.0, 500.0, "impulse ~ U[lo, hi]", length=2)
    time_s: tuple[float, ...] = param("s", 0.0, 120.0, "push start ~ U[lo, hi], from t = 0", length=2)
    duration_s: float = param("s", 0.001, 1.0, "push window (force = impulse / window)")


@dataclasses.dataclass(frozen=True)
class DisturbanceDistributionConfig:
    """What a robust rollout draws from its own seed, one entry per kind (unknown kinds are refused)."""

    payload: PayloadDrawConfig
    friction: FrictionDrawConfig
    push: PushDrawConfig


@dataclasses.dataclass(frozen=True)
class RobustCollectConfig:
    """Stage `robust_collect`: the collection's sampling (section collect: Q and command ranges,
    duration, shards, executor) with its own size and seed, every rollout under its own draw."""

    rollouts: int = param("rollouts", 1, 10_000_000, "how many rollouts")
    seed: int = param("-", 0, 2**31 - 1, "rollout i draws its Q, command and disturbance from (seed, i)")


@dataclasses.dataclass(frozen=True)
class RobustConfig:
    """The robust study: Q tuned under a distribution of disturbances (docs/robust.md)."""

    disturbances: DisturbanceDistributionConfig
    collect: RobustCollectConfig


KIND_RANGES = {"payload": ("mass_kg",), "friction": ("coefficient",), "push": ("impulse_Ns", "time_s")}
"""The [lo, hi] ranges of each kind, checked to be non-empty (quad.config.tree.check_robust)."""
