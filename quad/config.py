"""Typed configuration tree mirroring params.yaml, validated once at load.

Every leaf is declared with :func:`param`, which records its unit and bounds.
:func:`load_params` reads a YAML file and builds the tree; any problem (a
malformed file, an unknown or missing key, a wrong type, a value out of range)
raises :class:`ConfigError` with one message that names the field by its dotted
path and shows the offending value.

params.yaml is the single source of the values: the dataclasses hold no
defaults, so a file that omits a field is rejected rather than silently
completed.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import yaml

STATE_NAMES: tuple[str, ...] = (
    "roll", "pitch", "yaw", "px", "py", "pz", "wx", "wy", "wz", "vx", "vy", "vz",
)
"""The 12 body-state elements in the order of eq. 6 of the paper."""

LEG_NAMES: tuple[str, ...] = ("FL", "FR", "RL", "RR")


class ConfigError(ValueError):
    """A params file that cannot be used; the message names the field and value."""


def param(unit: str, lo: float | None = None, hi: float | None = None,
          doc: str = "", length: int | None = None) -> Any:
    """Declare a config leaf with its unit, inclusive bounds and (for lists) length."""
    return dataclasses.field(metadata={"unit": unit, "lo": lo, "hi": hi, "doc": doc, "length": length})


# ----------------------------------------------------------------------------- sections


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """The controller's model of the robot (Table I) and what it compensates."""

    mass_kg: float = param("kg", 1.0, 200.0, "single-rigid-body mass of the MPC model")
    com_B_m: tuple[float, ...] = param("m", -0.5, 0.5, "model COM in the trunk frame", length=3)
    inertia_B_kgm2: tuple[float, ...] = param("kg m^2", 1e-4, 10.0, "principal inertia about the COM", length=3)
    joint_damping_Nms_per_rad: float = param(
        "N m s/rad", 0.0, 20.0, "joint damping fed forward at the planned joint velocity")


@dataclasses.dataclass(frozen=True)
class SimConfig:
    control_tick_s: float = param("s", 1e-4, 0.01, "controller period; must divide mpc.step_s")
    physics_steps_per_tick: int = param("-", 1, 20, "MuJoCo steps per control tick")
    settle_s: float = param("s", 0.0, 5.0, "standing time before t = 0 (not recorded)")
    fall_height_m: float = param("m", 0.0, 1.0, "a trunk below this height is a fall")
    fall_tilt_rad: float = param("rad", 0.05, 3.14, "|roll| or |pitch| above this is a fall")
    initial_joint_noise_rad: float = param("rad", 0.0, 0.2, "std of seeded noise on the initial joint angles")


@dataclasses.dataclass(frozen=True)
class GaitConfig:
    kind: Literal["trot", "pace", "bound", "stand"] = param("-", doc="named phase-offset pattern")
    cycle_segments: int = param("MPC steps", 2, 100, "length of one gait cycle")
    stance_segments: int = param("MPC steps", 1, 100, "stance duration of each foot per cycle")


@dataclasses.dataclass(frozen=True)
class SwingConfig:
    apex_height_m: float = param("m", 0.0, 0.3, "swing apex above the lift-off height")
    raibert_gain_s: float = param("s", 0.0, 0.5, "foothold feedback on (v - v_des)")
    foothold_max_offset_m: float = param("m", 0.0, 0.5, "clamp of the Raibert offset from the hip")
    kp_B_N_per_m: tuple[float, ...] = param("N/m", 0.0, 1e4, "Cartesian swing stiffness (trunk axes)", length=3)
    kd_B_Ns_per_m: tuple[float, ...] = param("N s/m", 0.0, 1e3, "Cartesian swing damping (trunk axes)", length=3)


@dataclasses.dataclass(frozen=True)
class WbicConfig:
    """Whole-body impulse control (quad.control.wbic): task gains, QP weights, joint PD."""

    kp_orientation: float = param("1/s^2", 0.0, 1e4, "body orientation task stiffness")
    kd_orientation: float = param("1/s", 0.0, 1e3, "body orientation task damping")
    kp_position: float = param("1/s^2", 0.0, 1e4, "body (COM) position task stiffness")
    kd_position: float = param("1/s", 0.0, 1e3, "body (COM) position task damping")
    kp_swing: float = param("1/s^2", 0.0, 1e5, "swing-foot task stiffness")
    kd_swing: float = param("1/s", 0.0, 1e3, "swing-foot task damping")
    weight_floating_base: tuple[float, ...] = param(
        "-", 1e-6, 1e6, "relaxation QP weight on the floating-base acceleration change", length=6)
    weight_reaction_force: float = param("-", 1e-6, 1e6, "relaxation QP weight on the reaction-force change")
    kp_joint_Nm_per_rad: tuple[float, ...] = param("N m/rad", 0.0, 500.0, "joint PD (hip, thigh, calf)", length=3)
    kd_joint_Nms_per_rad: tuple[float, ...] = param("N m s/rad", 0.0, 50.0, "joint PD (hip, thigh, calf)",
                                                    length=3)
    pinv_damping: float = param("-", 0.0, 1.0, "damping of the (weighted) pseudo-inverses")
    max_qp_iterations: int = param("iterations", 1, 1000, "active-set iterations of the relaxation QP")


@dataclasses.dataclass(frozen=True)
class ControlConfig:
    stance: Literal["jtf", "wbic"] = param(
        "-", doc="ground-force controller: jtf = tau = J^T R^T f (eq. 14), wbic = whole-body impulse control")


@dataclasses.dataclass(frozen=True)
class StanceConfig:
    """Gains of the ground-force controllers (the one in use is control.stance)."""

    kd_N_s_per_m: float = param("N s/m", 0.0, 1e3, "light Cartesian damping of stance-foot velocity (jtf)")
    wbic: WbicConfig


@dataclasses.dataclass(frozen=True)
class OsqpConfig:
    eps_abs: float = param("-", 1e-9, 1.0)
    eps_rel: float = param("-", 1e-9, 1.0)
    rho: float = param("-", 1e-6, 1e6, "initial ADMM step size (the QP is scaled to a unit Hessian diagonal)")
    max_iter: int = param("-", 1, 100000)
    adaptive_rho_interval: int = param("iterations", 1, 10000, "fixed (not time-based) so solves are deterministic")
    scaling: int = param("iterations", 0, 100, "OSQP's Ruiz scaling passes (0: the QP is pre-scaled here)")
    check_termination: int = param("iterations", 1, 1000, "how often OSQP checks convergence")


@dataclasses.dataclass(frozen=True)
class MpcConfig:
    horizon_steps: int = param("steps", 1, 100)
    step_s: float = param("s", 1e-3, 0.2)
    desired_height_m: float = param("m", 0.1, 0.6, "desired COM height (the MPC state p_z)")
    friction_coefficient: float = param("-", 0.05, 2.0, "friction pyramid slope")
    force_z_min_N: float = param("N", 0.0, 1000.0)
    force_z_max_N: float = param("N", 1.0, 2000.0)
    r_weight: float = param("1/N^2", 0.0, 1.0, "R = r_weight * I on the forces")
    position_error_clamp_m: float = param("m", 0.0, 10.0, "reference xy kept within this of the actual xy")
    osqp: OsqpConfig
    q_sets: dict[str, dict[str, float]] = param("-", 0.0, 1e6, "named Q diagonals keyed by state element")


@dataclasses.dataclass(frozen=True)
class RecordingConfig:
    """MCAP logging rates (in control ticks between logged steps)."""

    collection_every_ticks: int = param("ticks", 1, 10000, "collections: default one MPC step (13)")
    single_run_every_ticks: int = param("ticks", 1, 10000, "quad sim --mcap/--rrd: default every tick")
    foxglove_in_collections: bool = param("-", doc="write Foxglove transform/arrow channels in collection shards")


@dataclasses.dataclass(frozen=True)
class ControllerReportConfig:
    """The `controller_report` stage: walk a command grid with named Q sets and both controllers."""

    q_sets: tuple[str, ...] = param("-", doc="names in mpc.q_sets")
    stance_kinds: tuple[str, ...] = param("-", doc="ground-force controllers to compare (jtf, wbic)")
    duration_s: float = param("s", 0.5, 120.0, "rollout length (rounded to whole gait cycles)")
    vx_mps: tuple[float, ...] = param("m/s", -2.0, 2.0, "grid of commanded vx")
    vy_mps: tuple[float, ...] = param("m/s", -2.0, 2.0, "grid of commanded vy")
    workers: int = param("processes", 0, 256, "0: one per core")


@dataclasses.dataclass(frozen=True)
class CollectConfig:
    """Stage `collect` (§IV-A): random Q and commands, simulated, logged to MCAP shards."""

    rollouts: int = param("rollouts", 1, 10_000_000, "how many rollouts (the paper: 45,000)")
    duration_s: float = param("s", 0.1, 120.0, "rollout length, rounded to whole gait cycles")
    seed: int = param("-", 0, 2**31 - 1, "rollout i draws its Q and command from a generator seeded by (seed, i)")
    q_range: tuple[float, ...] = param("-", 1e-6, 1e6, "Q_ii ~ U[lo, hi]", length=2)
    vx_range_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "commanded vx ~ U[lo, hi]", length=2)
    vy_range_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "commanded vy ~ U[lo, hi]", length=2)
    shard_size: int = param("rollouts", 1, 100_000, "rollouts per MCAP shard (the unit of work and of resume)")
    executor: Literal["local", "ray"] = param("-", doc="local process pool or a Ray cluster")
    workers: int = param("processes", 0, 4096, "local: worker processes, 0 = one per core; ray: 0 = all CPUs")
    ray_address: str = param("-", doc="'' starts a local Ray; 'auto' or 'ray://HOST:PORT' joins a cluster")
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
    threads: int = param("threads", 1, 256, "torch CPU threads (fixed, so that the weights are reproducible)")
    include_fallen: bool = param("-", doc="train on fallen rollouts too (their norms hold the last state)")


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
    q_range: tuple[float, ...] = param("-", 1e-6, 1e6, "Q kept inside [lo, hi] (the sampled domain)", length=2)


@dataclasses.dataclass(frozen=True)
class ValidateConfig:
    """Stage `validate` (§IV-F): optimised Q against the baselines, in simulation."""

    duration_s: float = param("s", 0.1, 120.0, "rollout length (that of collect, so norms compare)")
    baselines: tuple[str, ...] = param("-", doc="names in mpc.q_sets (the paper's: manual)")
    paper_nodes_vx_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "vx of the paper's validation commands")
    paper_nodes_vy_mps: tuple[float, ...] = param("m/s", -3.0, 3.0, "vy of the paper's validation commands")
    workers: int = param("processes", 0, 4096, "0: one per core")


@dataclasses.dataclass(frozen=True)
class Params:
    robot: RobotConfig
    sim: SimConfig
    control: ControlConfig
    gait: GaitConfig
    swing: SwingConfig
    stance: StanceConfig
    mpc: MpcConfig
    recording: RecordingConfig
    controller_report: ControllerReportConfig
    collect: CollectConfig
    dataset: DatasetConfig
    train: TrainConfig
    grid: GridConfig
    optimise: OptimiseConfig
    validate: ValidateConfig

    @property
    def ticks_per_mpc(self) -> int:
        return round(self.mpc.step_s / self.sim.control_tick_s)

    def with_stance(self, kind: str) -> Params:
        """The same params with another ground-force controller (jtf or wbic)."""
        return dataclasses.replace(self, control=dataclasses.replace(self.control, stance=kind))


# ----------------------------------------------------------------------------- loading


def load_params(path: str | Path) -> Params:
    """Read and validate a params file. Raises ConfigError naming file, field and value."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read params file ({exc.strerror})") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: malformed YAML: {exc}") from None
    try:
        return params_from_dict(raw)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def params_from_dict(raw: Any) -> Params:
    """Build and validate Params from a plain mapping (the parsed params.yaml)."""
    if not isinstance(raw, dict):
        raise ConfigError(f"top level must be a mapping, got {type(raw).__name__}")
    params = _build(Params, raw, "")
    _check_cross_fields(params)
    return params


def q_from_set(params: Params, name: str) -> list[float]:
    """The Q diagonal (eq. 6 order) of a named Q set in mpc.q_sets."""
    if name not in params.mpc.q_sets:
        raise ConfigError(f"mpc.q_sets: no Q set named {name!r} (have {sorted(params.mpc.q_sets)})")
    q = params.mpc.q_sets[name]
    return [float(q[s]) for s in STATE_NAMES]


def _build(cls: type, raw: Any, where: str) -> Any:
    if not isinstance(raw, dict):
        raise ConfigError(f"{where or 'top level'}: expected a mapping, got {raw!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        raise ConfigError(f"{_join(where, unknown[0])}: unknown key (allowed: {', '.join(fields)})")
    values = {}
    for name, field in fields.items():
        key = _join(where, name)
        if name not in raw:
            raise ConfigError(f"{key}: missing")
        values[name] = _leaf(hints[name], field.metadata, raw[name], key)
    return cls(**values)


def _join(where: str, name: str) -> str:
    return f"{where}.{name}" if where else name


def _leaf(tp: Any, meta: Any, value: Any, key: str) -> Any:
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, key)
    origin = get_origin(tp)
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{key}: {value!r} is not one of {list(allowed)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is float:
        return _number(value, meta, key, float)
    if tp is int:
        return _number(value, meta, key, int)
    if origin is tuple:
        if not isinstance(value, list) or not value:
            raise ConfigError(f"{key}: expected a non-empty list, got {value!r}")
        if meta.get("length") is not None and len(value) != meta["length"]:
            raise ConfigError(f"{key}: expected {meta['length']} numbers, got {len(value)} ({value!r})")
        if get_args(tp)[0] is str:
            bad = [v for v in value if not isinstance(v, str)]
            if bad:
                raise ConfigError(f"{key}: expected names, got {bad[0]!r}")
            return tuple(value)
        return tuple(_number(v, meta, f"{key}[{i}]", float) for i, v in enumerate(value))
    if origin is dict:
        return _q_sets(value, meta, key)
    raise TypeError(f"unsupported config type {tp} at {key}")  # a bug in this module, not user input


def _number(value: Any, meta: Any, key: str, kind: type) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{key}: expected a {kind.__name__}, got {value!r}")
    if kind is int and not isinstance(value, int):
        raise ConfigError(f"{key}: expected an integer, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{key}: must be finite, got {value!r}")
    lo, hi, unit = meta.get("lo"), meta.get("hi"), meta.get("unit", "")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(f"{key}: {value!r} is outside [{lo}, {hi}] {unit}".rstrip())
    return kind(value)


def _q_sets(value: Any, meta: Any, key: str) -> dict[str, dict[str, float]]:
    if not isinstance(value, dict) or not value:
        raise ConfigError(f"{key}: expected a mapping of named Q sets, got {value!r}")
    out = {}
    for set_name, q in value.items():
        where = f"{key}.{set_name}"
        if not isinstance(q, dict):
            raise ConfigError(f"{where}: expected a mapping from state element to weight, got {q!r}")
        unknown = sorted(set(q) - set(STATE_NAMES))
        if unknown:
            raise ConfigError(f"{where}.{unknown[0]}: unknown state element (allowed: {', '.join(STATE_NAMES)})")
        missing = [s for s in STATE_NAMES if s not in q]
        if missing:
            raise ConfigError(f"{where}.{missing[0]}: missing")
        out[str(set_name)] = {s: float(_number(q[s], meta, f"{where}.{s}", float)) for s in STATE_NAMES}
    return out


def _check_cross_fields(p: Params) -> None:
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
            raise ConfigError(f"controller_report.q_sets: {name!r} is not in mpc.q_sets ({sorted(p.mpc.q_sets)})")
    for kind in p.controller_report.stance_kinds:
        if kind not in ("jtf", "wbic"):
            raise ConfigError(f"controller_report.stance_kinds: {kind!r} is not one of ['jtf', 'wbic']")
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
                raise ConfigError(f"{key}: {name!r} is not in mpc.q_sets ({sorted(p.mpc.q_sets)})")
    if len(p.validate.paper_nodes_vx_mps) != len(p.validate.paper_nodes_vy_mps):
        raise ConfigError(f"validate.paper_nodes_vy_mps: {len(p.validate.paper_nodes_vy_mps)} values for "
                          f"{len(p.validate.paper_nodes_vx_mps)} in validate.paper_nodes_vx_mps")
    if p.mpc.force_z_min_N >= p.mpc.force_z_max_N:
        raise ConfigError(
            f"mpc.force_z_min_N: {p.mpc.force_z_min_N!r} must be below mpc.force_z_max_N = {p.mpc.force_z_max_N!r}")

