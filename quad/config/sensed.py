"""The params of stage ``sensed_validate`` (quad.methods.sensed_validate): the study's verdict with
the controller behind the sensor boundary (docs/estimation.md)."""

from __future__ import annotations

import dataclasses

from quad.config.fields import param


@dataclasses.dataclass(frozen=True)
class SensedValidateConfig:
    """The schedule to deploy (robust_offset's) and the constant baselines, each under truth and under
    the estimator, at robust.validate's commands and conditions, at the baselines' tuned nodes, and
    over a latency sweep."""

    baselines: tuple[str, ...] = param("-", doc="Q sets of mpc.q_sets to compare against (the first: the verdict's)")
    seeds: int = param("-", 1, 10_000, "paired seeds per condition and command")
    seed: int = param("-", 0, 2**31 - 1, "the paired seeds' key")
    node_seeds: int = param("-", 1, 10_000, "paired seeds at each tuned node (nominal)")
    latency_ms: tuple[float, ...] = param("ms", 0.0, 170.0, "the latency sweep: each way, sensors and motors")
    latency_seeds: int = param("-", 1, 10_000, "paired seeds per latency and command (nominal)")
    workers: int = param("-", 0, 1024, "0: the collection's executor and worker count")


@dataclasses.dataclass(frozen=True)
class SensedConfig:
    validate: SensedValidateConfig
