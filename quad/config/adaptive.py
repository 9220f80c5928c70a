"""The params section of the load-adaptation study (``adaptive``): Q over (command, load), and its validation.

The online payload estimate itself is the controller's (control.load_estimator), and the MPC's model
follows it with mpc.adapt_mass; this section is the study built on them (docs/adaptive.md): the
adaptive_tune stage tunes a Q schedule at each load level through the robust surrogate, and
adaptive_validate measures the estimate and the four ways of adapting (Q, model, both, neither).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from quad.config.fields import param


@dataclasses.dataclass(frozen=True)
class AdaptiveTuneConfig:
    """Stage `adaptive_tune`: Q at each load level. ``simulation``: the fixed robust schedule times one
    log-Q offset per level, tuned by CMA-ES in simulation at ``commands_*`` (quad.study.adaptive_offsets);
    ``surrogate``: robust.tune's objective and draws at each level through the robust surrogate, the
    payload of every draw set to the level (quad.study.adaptive_tune)."""

    loads_kg: tuple[float, ...] = param("kg", 0.0, 50.0, "load levels, increasing: 0 (no payload) or within "
                                        "robust.disturbances.payload.mass_kg (what the surrogate saw)")
    method: Literal["simulation", "surrogate"] = param("-", doc="simulation: an offset per level tuned in simulation;"
                                                       " surrogate: robust_tune at each level (docs/adaptive.md)")
    load_input: Literal["known", "estimate"] = param("-", doc="simulation: the load each candidate's Q follows while "
                                                     "tuned: known (the true load from the first tick) or estimate "
                                                     "(the online estimate, as deployed)")
    commands_vx_mps: tuple[float, ...] = param("m/s", -2.0, 2.0, "simulation: the commands tuned at (vx), away "
                                               "from adaptive.validate's")
    commands_vy_mps: tuple[float, ...] = param("m/s", -2.0, 2.0, "simulation: vy, in the order of commands_vx_mps")
    generations: int = param("generations", 1, 10_000, "simulation: CMA-ES generations per level")
    population: int = param("candidates", 4, 1000, "simulation: CMA-ES candidates per generation (from 4: fewer "
                            "leave CMA-ES no rank-mu update)")
    sigma: float = param("ln Q", 1e-3, 5.0, "simulation: CMA-ES's initial step on the offset")
    seeds: int = param("seeds", 1, 1000, "simulation: rollouts per command and candidate (common to all candidates)")
    seed: int = param("-", 0, 2**31 - 1, "simulation: seeds CMA-ES, the rollouts and their payload offsets")
    workers: int = param("processes", 0, 4096, "0: one per core")


@dataclasses.dataclass(frozen=True)
class AdaptiveValidateConfig:
    """Stage `adaptive_validate` (quad.methods.adaptive_validate): paired seeds throughout."""

    commands_vx_mps: tuple[float, ...] = param("m/s", -2.0, 2.0, "commanded vx, one per command")
    commands_vy_mps: tuple[float, ...] = param("m/s", -2.0, 2.0, "commanded vy, in the order of commands_vx_mps")
    payload_kg: tuple[float, ...] = param("kg", 0.0, 50.0, "payload levels of the four-way comparison")
    duration_s: float = param("s", 0.5, 120.0, "rollout length of the four-way comparison")
    seeds: int = param("seeds", 1, 100_000, "paired seeds per (payload, command, case)")
    step_at_s: float = param("s", 0.1, 120.0, "the estimator's step test: the payload put on at this time")
    step_duration_s: float = param("s", 0.5, 120.0, "the step test's rollout length")
    step_seeds: int = param("seeds", 1, 100_000, "seeds per payload level of the step test")
    settle_tolerance_kg: float = param("kg", 0.0, 10.0, "settled: the estimate stays within this of the payload")
    profile: str = param("-", doc="the command profile of the payload step and removal (quad.sim.profile)")
    profile_payload_kg: float = param("kg", 0.0, 50.0, "the payload put on (step) or taken off (removal)")
    profile_at_s: float = param("s", 0.1, 120.0, "when")
    profile_duration_s: float = param("s", 0.5, 120.0, "the profile runs' length")
    profile_seeds: int = param("seeds", 1, 100_000, "paired seeds per (profile run, method)")
    seed: int = param("-", 0, 2**31 - 1, "seeds the initial joint noise, payload offset and push direction")
    initial_joint_noise_rad: float = param("rad", 0.0, 0.2, "what makes the paired seeds differ")
    workers: int = param("processes", 0, 4096, "0: one per core")


@dataclasses.dataclass(frozen=True)
class AdaptiveConfig:
    """The load-adaptation study (docs/adaptive.md)."""

    tune: AdaptiveTuneConfig
    validate: AdaptiveValidateConfig
