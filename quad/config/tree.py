"""The whole params tree (one field per section of params.yaml) and the checks across sections."""

from __future__ import annotations

import dataclasses
import itertools
import re
import typing

import numpy as np

from quad.config.adaptive import AdaptiveConfig
from quad.config.controller import (
    PACKAGED_ROBOTS,
    STUDY_ROBOT,
    ControlConfig,
    GaitConfig,
    MpcConfig,
    RecordingConfig,
    RobotConfig,
    SimConfig,
    StanceConfig,
    SwingConfig,
)
from quad.config.fields import STATE_NAMES, ConfigError, short
from quad.config.robust import KIND_RANGES, RobustConfig
from quad.config.sensed import SensedConfig
from quad.config.sensing import EstimationConfig, LatencyConfig, SensorsConfig
from quad.config.study import (
    BaselinesConfig,
    CollectConfig,
    ControllerReportConfig,
    DatasetConfig,
    GridConfig,
    OptimiseConfig,
    ProfilesConfig,
    RefineConfig,
    RobustnessConfig,
    TrainConfig,
    ValidateConfig,
)
from quad.control.conditioning import check_condition, nominal_b


@dataclasses.dataclass(frozen=True)
class Params:
    robot: RobotConfig
    sim: SimConfig
    control: ControlConfig
    gait: GaitConfig
    swing: SwingConfig
    stance: StanceConfig
    mpc: MpcConfig
    estimation: EstimationConfig
    sensors: SensorsConfig
    latency: LatencyConfig
    recording: RecordingConfig
    controller_report: ControllerReportConfig
    collect: CollectConfig
    dataset: DatasetConfig
    train: TrainConfig
    grid: GridConfig
    optimise: OptimiseConfig
    validate: ValidateConfig
    baselines: BaselinesConfig
    profiles: ProfilesConfig
    robustness: RobustnessConfig
    refine: RefineConfig
    robust: RobustConfig
    adaptive: AdaptiveConfig
    sensed: SensedConfig

    @property
    def ticks_per_mpc(self) -> int:
        return round(self.mpc.step_s / self.sim.control_tick_s)

    def latency_ticks(self) -> tuple[int, int]:
        """(sensor, motor) delays in whole control ticks: latency.sensor_ms and motor_ms, rounded."""
        tick_ms = 1e3 * self.sim.control_tick_s
        return round(self.latency.sensor_ms / tick_ms), round(self.latency.motor_ms / tick_ms)

    def with_stance(self, kind: str) -> Params:
        """The same params with another ground-force controller (jtf or wbic)."""
        return dataclasses.replace(self, control=dataclasses.replace(self.control, stance=kind))

    def robust_collection(self) -> Params:
        """The same params with the robust collection's collect section: collect's ranges, shards and
        executor, with robust.collect's size, seed and duration (stages robust_collect, robust_dataset)."""
        r = self.robust.collect
        return dataclasses.replace(self, collect=dataclasses.replace(self.collect, rollouts=r.rollouts, seed=r.seed,
                                                                     duration_s=r.duration_s))



def check_cross_fields(p: Params) -> None:
    ratio = p.mpc.step_s / p.sim.control_tick_s
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise ConfigError(
            f"sim.control_tick_s: {p.sim.control_tick_s!r} does not divide mpc.step_s = {p.mpc.step_s!r} "
            f"into a whole number of ticks (ratio {ratio:.6f})")
    if p.gait.stance_segments > p.gait.cycle_segments:
        raise ConfigError(
            f"gait.stance_segments: {p.gait.stance_segments} exceeds gait.cycle_segments = {p.gait.cycle_segments}")
    for name in p.controller_report.q_sets:
        if name not in p.mpc.q_sets:
            raise ConfigError(f"controller_report.q_sets: {short(name)} is not in mpc.q_sets "
                              f"({short(sorted(p.mpc.q_sets), 120)})")
    for kind in p.controller_report.stance_kinds:
        if kind not in ("jtf", "wbic"):
            raise ConfigError(f"controller_report.stance_kinds: {short(kind)} is not one of ['jtf', 'wbic']")
    for key, (lo, hi) in (("collect.q_range", p.collect.q_range), ("collect.vx_range_mps", p.collect.vx_range_mps),
                          ("collect.vy_range_mps", p.collect.vy_range_mps), ("grid.vx_range_mps", p.grid.vx_range_mps),
                          ("grid.vy_range_mps", p.grid.vy_range_mps), ("optimise.q_range", p.optimise.q_range)):
        if lo >= hi:
            raise ConfigError(f"{key}: [{lo!r}, {hi!r}] is empty (lo must be below hi)")
    for key, (lo, hi) in (("grid.vx_range_mps", p.grid.vx_range_mps), ("grid.vy_range_mps", p.grid.vy_range_mps)):
        steps = (hi - lo) / p.grid.step_mps
        if abs(steps - round(steps)) > 1e-6:
            raise ConfigError(f"{key}: [{lo!r}, {hi!r}] is not a whole number of grid.step_mps = {p.grid.step_mps!r} "
                              f"({steps:.4f} steps)")
    if p.dataset.val_fraction + p.dataset.test_fraction >= 1.0:
        raise ConfigError(f"dataset.val_fraction + dataset.test_fraction: {p.dataset.val_fraction!r} + "
                          f"{p.dataset.test_fraction!r} leaves no training rollouts")
    if p.ticks_per_mpc % p.recording.collection_every_ticks:
        raise ConfigError(f"recording.collection_every_ticks: {p.recording.collection_every_ticks} does not divide "
                          f"the {p.ticks_per_mpc} ticks of an MPC step (the norms are taken at the MPC step)")
    for key, names in (("validate.baselines", p.validate.baselines), ("optimise.initial_q_set",
                                                                       (p.optimise.initial_q_set,))):
        for name in names:
            if name not in p.mpc.q_sets:
                raise ConfigError(f"{key}: {short(name)} is not in mpc.q_sets ({short(sorted(p.mpc.q_sets), 120)})")
    if len(p.validate.paper_nodes_vx_mps) != len(p.validate.paper_nodes_vy_mps):
        raise ConfigError(f"validate.paper_nodes_vy_mps: {len(p.validate.paper_nodes_vy_mps)} values for "
                          f"{len(p.validate.paper_nodes_vx_mps)} in validate.paper_nodes_vx_mps")
    problem = ray_address_problem(p.collect.ray_address)
    if problem:
        raise ConfigError(f"collect.ray_address: {short(p.collect.ray_address)} {problem}")
    check_latency(p)
    check_estimation(p)
    check_sensed(p)
    check_baselines(p)
    check_adaptation(p)
    check_refine(p)
    check_robust(p)
    check_adaptive(p)
    check_qp_conditioning(p)
    if p.mpc.force_z_min_N >= p.mpc.force_z_max_N:
        raise ConfigError(
            f"mpc.force_z_min_N: {p.mpc.force_z_min_N!r} must be below mpc.force_z_max_N = {p.mpc.force_z_max_N!r}")


_HOST = re.compile(r"[A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?|\[[0-9A-Fa-f:.]+\]")


def ray_address_problem(address: str) -> str | None:
    """Why ``address`` is not a Ray address (collect.ray_address: '' for a local Ray, ``auto``, or
    ``[ray://]HOST:PORT`` with a host name or IP (IPv6 in brackets) and a port 1-65535), or None."""
    if address in ("", "auto"):
        return None
    text = address[len("ray://"):] if address.startswith("ray://") else address
    host, sep, port = text.rpartition(":")
    if not sep or not _HOST.fullmatch(host):
        return "is not '', 'auto' or [ray://]HOST:PORT (a host name or IP address, then the port)"
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        return f"has port {short(port)}, not a number from 1 to 65535"
    return None


def check_qp_conditioning(p: Params) -> None:
    """The MPC's QP is well-posed for every Q the study uses: each Q set, and the upper corner of each
    sampled or searched range, with mpc.r_weight (quad.control.conditioning)."""
    uppers = [(f"mpc.q_sets.{name}", [float(q[s]) for s in STATE_NAMES]) for name, q in sorted(p.mpc.q_sets.items())]
    uppers += [(key, [hi] * len(STATE_NAMES)) for key, hi in
               (("collect.q_range", p.collect.q_range[1]), ("optimise.q_range", p.optimise.q_range[1]),
                ("baselines.q_range", p.baselines.q_range[1]))]
    for field, q_hi in uppers:
        problem = qp_problem(p, q_hi, field)
        if problem:
            raise ConfigError(problem)


def qp_problem(p: Params, q_hi, q_field: str) -> str | None:
    """None if every Q <= q_hi (12,) gives the MPC of ``p`` a well-conditioned QP, else the one-line problem
    naming ``q_field`` and mpc.r_weight (quad.control.conditioning)."""
    b_qp = nominal_b(horizon_steps=p.mpc.horizon_steps, step_s=p.mpc.step_s, height_m=p.mpc.desired_height_m,
                     mass_kg=p.robot.mass_kg, inertia_B=np.diag(p.robot.inertia_B_kgm2))
    return check_condition(b_qp, np.asarray(q_hi, dtype=float), p.mpc.r_weight, q_field=q_field)


def check_estimation(p: Params) -> None:
    """estimation.mode estimator: not (yet) with what it does not run, settling before t = 0."""
    if p.estimation.mode == "estimator" and p.sim.settle_s > 0:
        raise ConfigError(f"estimation.mode: estimator does not yet settle before t = 0: set sim.settle_s "
                          f"({p.sim.settle_s!r}) to 0")


def check_sensed(p: Params) -> None:
    """sensed.validate: known, distinct baselines; a latency sweep every point of which leaves the MPC a plan."""
    v = p.sensed.validate
    for name in v.baselines:
        if name not in p.mpc.q_sets:
            raise ConfigError(f"sensed.validate.baselines: {short(name)} is not in mpc.q_sets "
                              f"({short(sorted(p.mpc.q_sets), 120)})")
    if len(set(v.baselines)) != len(v.baselines):
        raise ConfigError(f"sensed.validate.baselines: {list(v.baselines)} names a Q set twice")
    horizon_ms = 1e3 * p.mpc.horizon_steps * p.mpc.step_s
    for ms in v.latency_ms:
        if 2 * ms >= horizon_ms:
            raise ConfigError(f"sensed.validate.latency_ms: {ms!r} ms each way is not shorter than half the MPC's "
                              f"horizon ({horizon_ms:.1f} ms)")


def check_latency(p: Params) -> None:
    """latency: the two delays together shorter than the MPC's horizon (a plan older than its
    horizon has nothing left to apply)."""
    horizon_ms = 1e3 * p.mpc.horizon_steps * p.mpc.step_s
    total_ms = p.latency.sensor_ms + p.latency.motor_ms
    if total_ms >= horizon_ms:
        raise ConfigError(f"latency.sensor_ms + latency.motor_ms: {p.latency.sensor_ms!r} + {p.latency.motor_ms!r} ms "
                          f"is not shorter than the MPC's horizon ({horizon_ms:.1f} ms: horizon_steps x step_s)")


TUNERS = ("dataset_best", "random", "cmaes", "bo")


def check_baselines(p: Params) -> None:
    """baselines: known tuners, nodes on the grid, a search range inside the collection's."""
    b = p.baselines
    for name in b.tuners:
        if name not in TUNERS:
            raise ConfigError(f"baselines.tuners: {name!r} is not one of {list(TUNERS)}")
    if len(set(b.tuners)) != len(b.tuners):
        raise ConfigError(f"baselines.tuners: {list(b.tuners)} names a tuner twice")
    lo, hi = b.q_range
    if lo >= hi:
        raise ConfigError(f"baselines.q_range: [{lo!r}, {hi!r}] is empty (lo must be below hi)")
    for key, values, (glo, ghi) in (("baselines.nodes_vx_mps", b.nodes_vx_mps, p.grid.vx_range_mps),
                                    ("baselines.nodes_vy_mps", b.nodes_vy_mps, p.grid.vy_range_mps)):
        for v in values:
            steps = (v - glo) / p.grid.step_mps
            if v < glo - 1e-9 or v > ghi + 1e-9 or abs(steps - round(steps)) > 1e-6:
                raise ConfigError(f"{key}: {v!r} is not a grid node ([{glo!r}, {ghi!r}] every {p.grid.step_mps!r})")

def check_adaptation(p: Params) -> None:
    """Cross-section checks of the profiles and robustness sections."""
    for key, names in (("profiles.baselines", p.profiles.baselines), ("robustness.baselines", p.robustness.baselines)):
        for name in names:
            if name not in p.mpc.q_sets:
                raise ConfigError(f"{key}: {name!r} is not in mpc.q_sets ({sorted(p.mpc.q_sets)})")
    for key, names, constant in (("profiles.schedules", p.profiles.schedules, p.profiles.baselines),
                                 ("robustness.schedules", p.robustness.schedules, p.robustness.baselines)):
        check_schedules(p, key, names)
        same = [n for n in names if n in constant]
        if same:
            raise ConfigError(f"{key}: {short(same[0])} is also a baseline Q set of the section (a method name twice)")
    f = p.profiles
    if f.payload_kg > 0 and f.payload_at_s >= f.duration_s:
        raise ConfigError(f"profiles.payload_at_s: {f.payload_at_s!r} s is not within the profiles' runs "
                          f"(profiles.duration_s = {f.duration_s!r} s)")
    check_paired_commands("robustness", p.robustness)


SCHEDULES = ("refined",)
"""Q schedules by name besides the tuners of baselines.tuners (the optimised one always runs)."""


def check_schedules(p: Params, key: str, names: tuple[str, ...]) -> None:
    """Each name refined or a tuner of baselines.tuners that tunes every node (BO with bo_nodes does not)."""
    nodes = len(p.baselines.nodes_vx_mps) * len(p.baselines.nodes_vy_mps)
    for name in names:
        if name not in SCHEDULES and name not in p.baselines.tuners:
            raise ConfigError(f"{key}: {short(name)} is neither refined nor a tuner of baselines.tuners "
                              f"({short(list(p.baselines.tuners), 120)}); the optimised schedule always runs")
        if name == "bo" and 0 < p.baselines.bo_nodes < nodes:
            raise ConfigError(f"{key}: 'bo' tunes only the first {p.baselines.bo_nodes} of the {nodes} tuned nodes "
                              "(baselines.bo_nodes), not a full grid to interpolate a schedule between")
    if len(set(names)) != len(names):
        raise ConfigError(f"{key}: {short(list(names), 120)} names a schedule twice")


GAIT_KINDS: tuple[str, ...] = typing.get_args(typing.get_type_hints(GaitConfig)["kind"])

# The lateral command each gait can follow, |vy| in m/s (absent: any the commands' own bounds allow),
# measured with the gait's reference Q (docs/controller.md, "Gaits"): the bound, a sagittal gait with
# the two feet of a pair side by side, falls at (0.7, -0.6) m/s and sinks to 0.17 m at (0.7, 0.6).
GAIT_MAX_VY_MPS: dict[str, float] = {"bound": 0.3}
# The same per packaged robot, where it follows less than GAIT_MAX_VY_MPS (docs/robots.md, "Its
# gaits"): the A1 pacing, whose two feet of a side swing together, rolls past 0.15 rad at |vy| = 0.6
# under every Q searched (and falls at (0, 0.6) under reference_a1), and walks |vy| <= 0.3 under
# reference_a1_pace.
ROBOT_GAIT_MAX_VY_MPS: dict[tuple[str, str], float] = {("a1", "pace"): 0.3}


def gait_max_vy_mps(kind: str, robot: str = "go2") -> float | None:
    """The largest |vy| (m/s) that gait ``kind`` follows on ``robot`` (robot.model), or None: any."""
    return ROBOT_GAIT_MAX_VY_MPS.get((robot, kind), GAIT_MAX_VY_MPS.get(kind))


def gait_refusal(kind: str, command: tuple[float, float], robot: str = "go2") -> str | None:
    """Why gait ``kind`` cannot follow ``command`` (vx, vy) m/s on ``robot`` (robot.model), or None if it can.

    gait.kind stand keeps every foot on the ground: it cannot follow a non-zero velocity command
    (measured: the robot slides and falls). A gait with a lateral limit (:func:`gait_max_vy_mps`:
    GAIT_MAX_VY_MPS, or ROBOT_GAIT_MAX_VY_MPS for the robot) cannot follow a larger |vy|.
    """
    vx, vy = command
    if kind == "stand" and (vx != 0.0 or vy != 0.0):
        return (f"gait.kind is stand (every foot always on the ground), which cannot follow the non-zero command "
                f"({vx:g}, {vy:g}) m/s: command (0, 0) or choose a walking gait")
    limit = gait_max_vy_mps(kind, robot)
    if limit is not None and abs(vy) > limit:
        on = f" on robot.model {robot}" if (robot, kind) in ROBOT_GAIT_MAX_VY_MPS else ""
        others = [g for g in ("trot", "pace") if g != kind and gait_max_vy_mps(g, robot) is None]
        return (f"gait.kind is {kind}{on}, which follows |vy| up to {limit:g} m/s, not the command ({vx:g}, {vy:g}) "
                f"m/s: keep |vy| <= {limit:g}" + (f" or choose {' or '.join(others)}" if others else ""))
    return None


def reference_q_set(p: Params) -> str:
    """The Q set a run takes when it names none: the first of ``reference_<robot>_<gait>``,
    ``reference_<robot>``, ``reference_<gait>`` that mpc.q_sets holds, else ``reference`` (robot: a
    packaged robot other than the Go2, for which ``reference`` was tuned; gait: other than trot).
    Each was tuned for its robot or gait (studies/tune_reference_q.py; docs/controller.md, "Gaits",
    and docs/robots.md)."""
    robot = p.robot.model in PACKAGED_ROBOTS and p.robot.model != STUDY_ROBOT
    gait = p.gait.kind != "trot"
    names = ([f"reference_{p.robot.model}_{p.gait.kind}"] if robot and gait else []) + \
        ([f"reference_{p.robot.model}"] if robot else []) + ([f"reference_{p.gait.kind}"] if gait else [])
    return next((n for n in names if n in p.mpc.q_sets), "reference")


def check_paired_commands(key: str, section, *, at_least_one: bool = True) -> None:
    """A section's commands_vx_mps and commands_vy_mps pair up: as many of each (and, if
    ``at_least_one``, not none); ConfigError naming ``key``.commands_vy_mps otherwise."""
    vx, vy = section.commands_vx_mps, section.commands_vy_mps
    if len(vx) != len(vy) or (at_least_one and not vx):
        raise ConfigError(f"{key}.commands_vy_mps: {len(vy)} values for {len(vx)} in {key}.commands_vx_mps"
                          + (" (need the same, at least one)" if at_least_one else ""))


def check_adaptive(p: Params) -> None:
    """adaptive: load levels increasing, within the robust collection's payload range; commands paired
    (tune's and validate's);
    the step and the profile's payload event within their runs; sim.disturbance's payload times in order."""
    loads = p.adaptive.tune.loads_kg
    lo, hi = p.robust.disturbances.payload.mass_kg
    if not loads or any(b <= a for a, b in itertools.pairwise(loads)):
        raise ConfigError(f"adaptive.tune.loads_kg: {short(list(loads))} must be at least one level, increasing")
    if loads[-1] > hi or any(0 < load < lo for load in loads):
        raise ConfigError(f"adaptive.tune.loads_kg: {short(list(loads))} reaches outside 0 and "
                          f"robust.disturbances.payload.mass_kg [{lo:g}, {hi:g}] (the surrogate saw no such load)")
    check_paired_commands("adaptive.tune", p.adaptive.tune)
    v = p.adaptive.validate
    check_paired_commands("adaptive.validate", v)
    for key, at, length in (("step_at_s", v.step_at_s, v.step_duration_s),
                            ("profile_at_s", v.profile_at_s, v.profile_duration_s)):
        if at >= length:
            raise ConfigError(f"adaptive.validate.{key}: {at!r} s is not within its run ({length!r} s)")
    d = p.sim.disturbance
    if 0 < d.payload_off_s <= d.payload_at_s:
        raise ConfigError(f"sim.disturbance.payload_off_s: {d.payload_off_s!r} s is not after payload_at_s = "
                          f"{d.payload_at_s!r} s")


def check_robust(p: Params) -> None:
    """robust.disturbances: each range [lo, hi] with lo <= hi (lo == hi: a fixed value), the payload's
    offset box likewise per axis, and pushes that start within a collected rollout."""
    d = p.robust.disturbances
    for kind, names in KIND_RANGES.items():
        for name in names:
            lo, hi = getattr(getattr(d, kind), name)
            if lo > hi:
                raise ConfigError(f"robust.disturbances.{kind}.{name}: [{lo!r}, {hi!r}] is inverted (lo must not "
                                  "exceed hi)")
    for axis, lo, hi in zip("xyz", d.payload.offset_lo_B_m, d.payload.offset_hi_B_m, strict=True):
        if lo > hi:
            raise ConfigError(f"robust.disturbances.payload.offset_lo_B_m: {lo!r} exceeds offset_hi_B_m = {hi!r} "
                              f"on the {axis} axis")
    if p.robust.tune.initial_q_set not in p.mpc.q_sets:
        raise ConfigError(f"robust.tune.initial_q_set: {short(p.robust.tune.initial_q_set)} is not in mpc.q_sets "
                          f"({short(sorted(p.mpc.q_sets), 120)})")
    v = p.robust.validate
    check_schedules(p, "robust.validate.schedules", v.schedules)
    for name in v.baselines:
        if name not in p.mpc.q_sets:
            raise ConfigError(f"robust.validate.baselines: {short(name)} is not in mpc.q_sets")
    check_paired_commands("robust.validate", v, at_least_one=False)
    check_paired_commands("robust.offset", p.robust.offset)
    if d.push.probability > 0 and d.push.time_s[1] >= p.robust.collect.duration_s:
        raise ConfigError(f"robust.disturbances.push.time_s: {d.push.time_s[1]!r} s is not within a collected rollout "
                          f"(robust.collect.duration_s = {p.robust.collect.duration_s!r} s)")


def check_refine(p: Params) -> None:
    """refine: enough candidates per node for the batch it keeps."""
    r = p.refine
    if r.random_starts + 2 < r.per_node:
        raise ConfigError(f"refine.per_node: {r.per_node} exceeds the {r.random_starts + 2} candidates per node "
                          "(refine.random_starts + the tuned Q + the best seen)")
