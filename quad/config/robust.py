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
from typing import Literal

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
    shards, executor) with its own size, seed and duration, every rollout under its own draw."""

    rollouts: int = param("rollouts", 1, 10_000_000, "how many rollouts")
    seed: int = param("-", 0, 2**31 - 1, "rollout i draws its Q, command and disturbance from (seed, i)")
    duration_s: float = param("s", 0.1, 120.0, "rollout length, rounded to whole gait cycles (time to fall or "
                              "recover after a push)")


@dataclasses.dataclass(frozen=True)
class RobustTrainConfig:
    """Stage `robust_train`: the robust surrogate (quad.surrogate.robust_model), with the network,
    optimiser and early stopping of section train (one network, seed train.seed)."""

    fall_weight: float = param("-", 0.0, 1e3, "weight of the fall head's cross-entropy beside the norms' MSE")


@dataclasses.dataclass(frozen=True)
class RobustTuneConfig:
    """Stage `robust_tune`: Q per grid node through the robust surrogate, under the same disturbance
    samples for every node and candidate (common random numbers); quad.study.robust_tune."""

    objective: Literal["chance", "cvar"] = param("-", doc="chance: mean composite, P(fall) <= max_fall_probability; "
                                                  "cvar: CVaR of the composite, a fall at fall_cost")
    samples: int = param("draws", 1, 100_000, "disturbance draws from robust.disturbances per node")
    seed: int = param("-", 0, 2**31 - 1, "seed of the draws")
    max_fall_probability: float = param("-", 0.0, 1.0, "chance: the bound on the mean predicted P(fall)")
    cvar_tail: float = param("-", 0.001, 1.0, "cvar: the worst share of the draws averaged")
    fall_cost: float = param("x manual", 0.0, 1e3, "cvar: a fall's cost, in units of the manual Q's composite "
                             "(the yardstick's)")
    yardstick: Literal["mean", "draw"] = param("-", doc="what a draw's composite is divided by: the manual Q's mean "
                                              "predicted composite over the draws (mean), or its prediction at the "
                                              "same draw (draw: the tail is where Q loses most against manual)")
    height_margin: float = param("-", 0.0, 10.0, "guard: mean predicted e_pz at most (1 + margin) x the manual Q's")
    norm_margin: float = param("-", 0.0, 100.0, "guard: each mean predicted norm at most (1 + margin) x the manual's")
    penalty_weight: float = param("-", 0.0, 1e9, "weight of the squared violation of the constraint and the guards")
    iterations: int = param("steps", 1, 100_000, "Adam steps on log Q (q_range and smoothness: section optimise)")
    learning_rate: float = param("-", 1e-6, 10.0)
    initial_q_set: str = param("-", doc="name in mpc.q_sets: the constant Q every node starts from (the guards and "
                               "the yardstick stay the manual Q's)")


@dataclasses.dataclass(frozen=True)
class RobustRefineConfig:
    """Stage `robust_refine`: the robust surrogate as a model-based optimiser (quad.methods.robust_refine)."""

    rounds: int = param("rounds", 0, 100, "simulate, warm-start the surrogate, re-tune (0: the tuned Q as is)")
    per_node: int = param("rollouts", 1, 1000, "per grid node and round: the tuned Q and per_node - 1 around it")
    spread: float = param("ln Q", 0.0, 5.0, "std of the proposals around the tuned Q, per element of ln Q")
    epochs: int = param("epochs", 1, 10_000, "warm-start epochs per round (section train's batch and rate)")
    seed: int = param("-", 0, 2**31 - 1, "seeds the proposals, their draws and their simulator seeds")
    workers: int = param("processes", 0, 4096, "0: one per core")


@dataclasses.dataclass(frozen=True)
class RobustBaselinesConfig:
    """Stage `robust_baselines`: the tuners of baselines.tuners (their settings, nodes and search range)
    on the robust objective, each rollout under its own draw (quad.methods.robust_baselines)."""

    budget: int = param("rollouts", 1, 100_000, "rollouts per node and tuner: the robust surrogate's per grid node "
                        "(its collection and refinement)")
    seed: int = param("-", 0, 2**31 - 1, "seeds the draws of the tuners' rollouts")
    workers: int = param("processes", 0, 4096, "0: one per core")


@dataclasses.dataclass(frozen=True)
class RobustValidateConfig:
    """Stage `robust_validate`: every Q method under fixed disturbance conditions, paired seeds
    (quad.methods.robust_validate); fall rates with Wilson intervals."""

    schedules: tuple[str, ...] = param("-", doc="nominal schedules beside the robust and optimised ones: refined or "
                                       "a tuner of baselines.tuners")
    baselines: tuple[str, ...] = param("-", doc="constant Q sets of mpc.q_sets")
    commands_vx_mps: tuple[float, ...] = param("m/s", -2.0, 2.0, "commanded vx, one per command")
    commands_vy_mps: tuple[float, ...] = param("m/s", -2.0, 2.0, "commanded vy, in the order of commands_vx_mps")
    payload_kg: tuple[float, ...] = param("kg", 0.0, 50.0, "payload levels, each alone")
    friction_coefficient: tuple[float, ...] = param("-", 0.01, 3.0, "friction levels, each alone")
    push_impulse_Ns: tuple[float, ...] = param("N s", 0.0, 500.0, "push levels, each alone (direction drawn per seed)")
    combined_payload_kg: float = param("kg", 0.0, 50.0, "the payload of the two combined conditions")
    combined_friction_coefficient: float = param("-", 0.01, 3.0, "payload + low friction: the friction")
    combined_push_impulse_Ns: float = param("N s", 0.0, 500.0, "payload + push: the impulse")
    push_time_s: float = param("s", 0.0, 120.0, "push start (over robust.disturbances.push.duration_s)")
    duration_s: float = param("s", 0.5, 120.0, "rollout length")
    seeds: int = param("seeds", 1, 100_000, "paired seeds per condition, command and method")
    seed: int = param("-", 0, 2**31 - 1, "seeds the initial joint noise, payload offset and push direction")
    initial_joint_noise_rad: float = param("rad", 0.0, 0.2, "what makes the paired seeds differ")
    node_seeds: int = param("seeds", 1, 100_000, "at each tuned node: paired draws from robust.disturbances")
    workers: int = param("processes", 0, 4096, "0: one per core")


@dataclasses.dataclass(frozen=True)
class RobustOffsetConfig:
    """Stage `robust_offset`: the robust schedule times one log-Q offset, tuned by CMA-ES in simulation
    under every condition of robust.validate (quad.study.robust_offset)."""

    commands_vx_mps: tuple[float, ...] = param("m/s", -2.0, 2.0, "the commands tuned at (vx), away from "
                                               "robust.validate's")
    commands_vy_mps: tuple[float, ...] = param("m/s", -2.0, 2.0, "vy, in the order of commands_vx_mps")
    objective: Literal["worst", "mean"] = param("-", doc="worst: the largest over the conditions of the mean "
                                                "composite ratio against the manual Q (over commands and seeds); "
                                                "mean: the mean ratio over every rollout")
    generations: int = param("generations", 1, 10_000, "CMA-ES generations")
    population: int = param("candidates", 4, 1000, "CMA-ES candidates per generation (from 4: fewer leave CMA-ES "
                            "no rank-mu update)")
    sigma: float = param("ln Q", 1e-3, 5.0, "CMA-ES's initial step on the offset")
    seeds: int = param("seeds", 1, 1000, "rollouts per command and condition (common to all candidates)")
    seed: int = param("-", 0, 2**31 - 1, "seeds CMA-ES, the rollouts and their payload offsets")
    workers: int = param("processes", 0, 4096, "0: one per core")


@dataclasses.dataclass(frozen=True)
class RobustConfig:
    """The robust study: Q tuned under a distribution of disturbances (docs/robust.md)."""

    disturbances: DisturbanceDistributionConfig
    collect: RobustCollectConfig
    train: RobustTrainConfig
    tune: RobustTuneConfig
    refine: RobustRefineConfig
    baselines: RobustBaselinesConfig
    validate: RobustValidateConfig
    offset: RobustOffsetConfig


KIND_RANGES = {"payload": ("mass_kg",), "friction": ("coefficient",), "push": ("impulse_Ns", "time_s")}
"""The [lo, hi] ranges of each kind, checked to be non-empty (quad.config.tree.check_robust)."""
