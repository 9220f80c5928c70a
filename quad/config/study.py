"""The params sections of the study's stages (controller_report, collect, dataset, train, grid, optimise,
validate): how many rollouts, which seeds, how the network is trained and Q optimised. Editing this file
does not change what a rollout is."""

from __future__ import annotations

import dataclasses
from typing import Literal

from quad.config.fields import Q_MAX, param


@dataclasses.dataclass(frozen=True)
class ControllerReportConfig:
    """The `controller_report` stage: walk a command grid with named Q sets and both controllers."""

    q_sets: tuple[str, ...] = param("-", doc="names in mpc.q_sets")
    stance_kinds: tuple[str, ...] = param("-", doc="ground-force controllers to compare (jtf, wbic)")
    duration_s: float = param("s", 0.5, 120.0, "rollout length (rounded to whole gait cycles)")
    vx_mps: tuple[float, ...] = param("m/s", -2.0, 2.0, "grid of commanded vx")
    vy_mps: tuple[float, ...] = param("m/s", -2.0, 2.0, "grid of commanded vy")
    gaits: tuple[str, ...] = param("-", doc="more gaits (gait.kind) to walk the grid under WBIC, each with its Q set")
    gait_q_sets: tuple[str, ...] = param("-", doc="the Q set (mpc.q_sets) of each of gaits, in the same order")
    workers: int = param("processes", 0, 256, "0: one per core")


@dataclasses.dataclass(frozen=True)
class CollectConfig:
    """Stage `collect` (§IV-A): random Q and commands, simulated, logged to MCAP shards."""

    rollouts: int = param("rollouts", 1, 10_000_000, "how many rollouts (the paper: 45,000)")
    duration_s: float = param("s", 0.1, 120.0, "rollout length, rounded to whole gait cycles")
    seed: int = param("-", 0, 2**31 - 1, "rollout i draws its Q and command from a generator seeded by (seed, i)")
    q_range: tuple[float, ...] = param("-", 1e-6, Q_MAX, "Q_ii ~ U[lo, hi]", length=2)
    vx_range_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "commanded vx ~ U[lo, hi]", length=2)
    vy_range_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "commanded vy ~ U[lo, hi]", length=2)
    shard_size: int = param("rollouts", 1, 100_000, "rollouts per MCAP shard (the unit of work and of resume)")
    executor: Literal["local", "ray"] = param("-", doc="local process pool or a Ray cluster")
    workers: int = param("processes", 0, 4096, "local: worker processes, 0 = one per core; ray: 0 = all CPUs")
    ray_address: str = param("-", doc="'' starts a local Ray; 'auto' or 'ray://HOST:PORT' joins a cluster")
    ray_connect_timeout_s: float = param("s", 1.0, 600.0, "joining ray_address gives up after this long "
                                         "(one line naming the address, exit 2)")
    max_in_flight_per_worker: int = param("shards", 1, 64, "backpressure: shards submitted ahead per worker")
    max_retries: int = param("attempts", 0, 100, "retries of a shard whose worker died")


@dataclasses.dataclass(frozen=True)
class DatasetConfig:
    """Stage `dataset` (§IV-B): error norms per rollout, read from the MCAP logs, and the split."""

    seed: int = param("-", 0, 2**31 - 1, "seed of the train/val/test split (by rollout)")
    val_fraction: float = param("-", 0.0, 0.5, "share of rollouts in the validation split")
    test_fraction: float = param("-", 0.0, 0.5, "share of rollouts in the test split")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Stage `train` (§III-A, §IV-C): the FCNN (Q, x_des) -> 12 norms + composite."""

    hidden_layers: int = param("layers", 1, 32, "fully connected ReLU layers (the paper: 4)")
    hidden_units: int = param("units", 1, 8192, "units per hidden layer (the paper: 256)")
    learning_rate: float = param("-", 1e-7, 1.0, "Adam step size")
    weight_decay: float = param("-", 0.0, 1.0, "Adam L2 weight decay")
    batch_size: int = param("samples", 1, 1_000_000, "minibatch size")
    max_epochs: int = param("epochs", 1, 100_000, "upper bound on training epochs")
    patience: int = param("epochs", 1, 100_000, "early stopping: epochs without a better validation loss")
    seed: int = param("-", 0, 2**31 - 1, "initial weights and minibatch order")
    threads: int = param("threads", 1, 256, "CPU threads of training: min(threads, ensemble) members at a time, "
                         "one process each with threads // that torch threads (quad.study.train)")
    include_fallen: bool = param("-", doc="train on fallen rollouts too (their norms hold the last state)")
    ensemble: int = param("networks", 1, 100, "ensemble members, member k trained with seed train.seed + k")


@dataclasses.dataclass(frozen=True)
class GridConfig:
    """Stage `grid` (§IV-D): velocity nodes, each rollout at its nearest node, the best per node."""

    step_mps: float = param("m/s", 0.01, 2.0, "node spacing on both axes")
    vx_range_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "first and last node in vx", length=2)
    vy_range_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "first and last node in vy", length=2)


@dataclasses.dataclass(frozen=True)
class OptimiseConfig:
    """Stage `optimise` (§IV-E): Q per node by gradient descent through the frozen network."""

    objective: Literal["match_best", "composite"] = param(
        "-", doc="match_best: predicted norms -> the node's best norms (the paper); composite: minimise it")
    initial_q_set: str = param("-", doc="name in mpc.q_sets: the constant Q every node starts from")
    iterations: int = param("steps", 1, 1_000_000, "Adam steps on log Q")
    learning_rate: float = param("-", 1e-6, 10.0, "Adam step size on log Q")
    smoothness_weight: float = param("-", 0.0, 1e6, "penalty on squared log-Q differences of neighbouring nodes")
    q_range: tuple[float, ...] = param("-", 1e-6, Q_MAX, "Q kept inside [lo, hi] (the sampled domain)", length=2)
    uncertainty_weight: float = param("-", 0.0, 1e3, "pessimism: + weight x the members' std of the scaled composite")


@dataclasses.dataclass(frozen=True)
class ValidateConfig:
    """Stage `validate` (§IV-F): optimised Q against the baselines, in simulation."""

    duration_s: float = param("s", 0.1, 120.0, "rollout length (that of collect, so norms compare)")
    baselines: tuple[str, ...] = param("-", doc="names in mpc.q_sets (the paper's: manual)")
    paper_nodes_vx_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "vx of the paper's validation commands")
    paper_nodes_vy_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "vy of the paper's validation commands")
    workers: int = param("processes", 0, 4096, "0: one per core")
    seeds: int = param("rollouts", 1, 1000, "rollouts per method and node, differing only in the initial condition")
    seed: int = param("-", 0, 2**31 - 1, "validation seed k runs the simulator seeded by (seed, k)")
    initial_joint_noise_rad: float = param("rad", 0.0, 0.5, "std of the seeded noise on the initial joint angles")


@dataclasses.dataclass(frozen=True)
class BaselinesConfig:
    """Stage `baselines`: tuners given the refined method's total rollouts per node, at the node's exact command."""

    tuners: tuple[str, ...] = param("-", doc="dataset_best | random | cmaes | bo")
    budget: int = param("rollouts", 1, 1_000_000, "rollouts per node and tuner (271: (45,000 + 7,800 refined) / 195)")
    nodes_vx_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "vx of the tuned nodes (grid nodes)")
    nodes_vy_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "vy of the tuned nodes (all pairs with nodes_vx_mps)")
    bo_nodes: int = param("nodes", 0, 100_000, "BO runs at the first this many nodes (0: all; its GP fit is slow)")
    seed: int = param("-", 0, 2**31 - 1, "tuner draws and rollouts seeded by (seed, node, tuner, evaluation)")
    q_range: tuple[float, ...] = param("-", 1e-6, Q_MAX, "Q_ii searched in [lo, hi] (the collection's)", length=2)
    cmaes_population: int = param("candidates", 2, 1000, "CMA-ES population per generation")
    cmaes_sigma: float = param("-", 1e-3, 10.0, "CMA-ES initial step size on natural log Q")
    bo_startup_trials: int = param("rollouts", 1, 10_000, "BO: random trials before the GP is used")
    batch: int = param("rollouts", 1, 10_000, "random and BO: evaluations asked per round (parallelism)")
    workers: int = param("processes", 0, 4096, "0: one per core")




@dataclasses.dataclass(frozen=True)
class ProfilesConfig:
    """Stage `profiles`: the Q schedules (optimised, and those of schedules) against the baselines under
    time-varying commands."""

    names: tuple[str, ...] = param("-", doc="built-in command profiles (quad.sim.profile: ramp, steps, figure8)")
    baselines: tuple[str, ...] = param("-", doc="constant Q sets (mpc.q_sets) run beside the schedule")
    schedules: tuple[str, ...] = param("-", doc="Q schedules run beside the optimised one: refined (the refine "
                                       "stage's) or a tuner of baselines.tuners (log-Q bilinear between its tuned "
                                       "nodes, clamped at the edges); at least one")
    duration_s: float = param("s", 0.5, 120.0, "rollout length (the built-ins span 10 s)")
    seeds: int = param("seeds", 1, 10_000, "paired seeds per (profile, method)")
    seed: int = param("-", 0, 2**31 - 1, "seed j of a run is derived from (seed, j)")
    initial_joint_noise_rad: float = param("rad", 0.0, 0.2, "std of the seeded initial joint noise that makes "
                                           "seeds differ (replaces sim.initial_joint_noise_rad here)")
    workers: int = param("processes", 0, 4096, "0: one per core")
    payload_kg: float = param("kg", 0.0, 50.0, "the load-change profiles' payload: put on at payload_at_s (payload "
                                                "step) or carried from the start and taken off then (payload "
                                                "removed); 0: neither is run")
    payload_at_s: float = param("s", 0.1, 120.0, "when the payload goes on or comes off (within duration_s)")
    payload_profile: str = param("-", doc="the command profile walked while the load changes (quad.sim.profile)")


@dataclasses.dataclass(frozen=True)
class RobustnessConfig:
    """Stage `robustness`: the Q schedules vs the baselines under payloads, friction and pushes (sim.disturbance).

    Each disturbance is varied alone (the others off) over its levels, at every command."""

    baselines: tuple[str, ...] = param("-", doc="constant Q sets (mpc.q_sets) run beside the tuned Q")
    schedules: tuple[str, ...] = param("-", doc="Q schedules run beside the optimised one (profiles.schedules' "
                                       "choices)")
    commands_vx_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "vx of the commands (the paper's two first)")
    commands_vy_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "vy of the commands")
    payload_kg: tuple[float, ...] = param("kg", 0.0, 50.0, "payload levels (at sim.disturbance.payload_offset_B_m)")
    friction_coefficient: tuple[float, ...] = param("-", 0.01, 3.0, "ground friction levels")
    push_impulse_Ns: tuple[float, ...] = param("N s", 0.0, 500.0, "push levels (direction drawn per seed, "
                                               "at sim.disturbance.push_time_s)")
    duration_s: float = param("s", 0.5, 120.0, "rollout length (long enough to recover from the push)")
    seeds: int = param("seeds", 1, 10_000, "paired seeds per (level, command, method)")
    seed: int = param("-", 0, 2**31 - 1, "seed j of a run is derived from (seed, j)")
    initial_joint_noise_rad: float = param("rad", 0.0, 0.2, "std of the seeded initial joint noise that makes "
                                           "seeds differ (replaces sim.initial_joint_noise_rad here)")
    workers: int = param("processes", 0, 4096, "0: one per core")


@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """Stage `refine`: rounds of model-based refinement (propose with the ensemble, simulate, retrain, re-optimise)."""

    rounds: int = param("rounds", 1, 100, "propose / simulate / retrain / re-optimise rounds")
    per_node: int = param("rollouts", 1, 1000, "Q proposed and simulated per grid node and round")
    kappa: float = param("-", 0.0, 100.0, "lower confidence bound: mean - kappa x members' std of the composite")
    objective: Literal["match_best", "composite"] = param(
        "-", doc="objective of the re-optimised schedule (optimise.objective's choices)")
    ensemble: int = param("members", 1, 64, "networks (the train stage's members; more: bootstrap warm starts)")
    random_starts: int = param("starts", 0, 1000, "random starts per node besides the tuned Q and the best seen")
    iterations: int = param("steps", 1, 100_000, "Adam steps on log Q per proposal round")
    learning_rate: float = param("-", 1e-6, 10.0, "Adam step size on log Q (proposals)")
    trust_radius: float = param("ln Q", 0.01, 10.0, "a proposal moves at most this far from its start, per ln Q")
    min_distance: float = param("ln Q", 0.0, 100.0, "proposals of a node at least this far apart (Euclidean, ln Q)")
    epochs: int = param("epochs", 1, 10_000, "warm-start epochs per member and round")
    train_learning_rate: float = param("-", 1e-7, 1.0, "Adam step size of the warm-start retraining")
    replay_rows: int = param("rows", 0, 100_000_000, "collection rows resampled per member and round besides "
                             "every refinement row (0: all)")
    seed: int = param("-", 0, 2**31 - 1, "random starts, bootstrap resamples, rollout seeds (seed, round, node, k)")
    shard_size: int = param("rollouts", 1, 100_000, "rollouts per MCAP shard of the refinement's rollouts")
    threads: int = param("threads", 1, 256, "torch CPU threads of the proposals, retraining and re-optimisation")
    workers: int = param("processes", 0, 4096, "0: one per core")
