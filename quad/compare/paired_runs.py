"""Paired closed-loop runs of several Q methods, and their comparison with bootstrap CIs over seeds.

The one engine of closed-loop comparisons: the `validate`, `profiles` and `robustness` stages (and
the benches that validate a tuned Q) build :class:`Run` s and call :func:`run_all`. A :class:`Run` is
one rollout: a method (a Q schedule: optimised, refined, a tuner's (quad.methods.schedules); or a
constant named Q set), a command (constant, or a profile of quad.sim.profile), a seed, and the params it runs under (the
disturbance already in ``params.sim.disturbance``). Every method of a comparison runs on the same seeds (the same
initial joint noise and, for pushes, the same direction), so differences are taken per seed
and given with the paired bootstrap CIs of quad.compare.stats.

Norms are the dataset's (quad.metrics.held_norms at the MPC step, against the
time-varying reference; a fall holds its last error to the end of the planned window).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import polars as pl

from quad.compare import stats
from quad.config import STATE_NAMES, Params
from quad.metrics import composite_norm, held_norms
from quad.parallel import ExecutorSpec, ray_session, run_tasks
from quad.sampling import derive_seed
from quad.sim.profile import resolve
from quad.sim.rollout import RolloutResult, rollout
from quad.sim.summary import estimate_errors
from quad.store.load_q_table import LoadQSchedule
from quad.store.q_table import QSchedule

OPTIMISED = "optimised"
"""The method name of the optimise stage's Q schedule."""


def seed_of(seed: int, j: int) -> int:
    """The simulator seed of paired seed j (the same for every method)."""
    return derive_seed(seed, j, 3)


def with_noise(params: Params, noise_rad: float) -> Params:
    """params with sim.initial_joint_noise_rad replaced (what makes the paired seeds differ)."""
    return dataclasses.replace(params, sim=dataclasses.replace(params.sim, initial_joint_noise_rad=noise_rad))


@dataclasses.dataclass(frozen=True)
class Run:
    """One rollout. schedule (a schedule method), load_schedule (a schedule over (command, load),
    quad.store.load_q_table) or q (a constant Q (12,)); command (vx, vy) or profile (a built-in name
    or file); labels: the columns that identify its comparison group. oracle_load: the load schedule
    and mpc.adapt_mass follow the true payload instead of the online estimate. keep_load: the trace
    holds the payload and its estimate at every tick (time_s, payload_kg, load_estimate_kg)."""

    params: Params
    method: str
    seed_index: int
    seed: int
    duration_s: float
    labels: tuple[tuple[str, object], ...]
    q: tuple[float, ...] | None = None
    schedule: QSchedule | None = None
    command: tuple[float, float] | None = None
    profile: str | None = None
    keep_trace: bool = False
    keep_result: bool = False
    load_schedule: LoadQSchedule | None = None
    oracle_load: bool = False
    keep_load: bool = False

    def label(self, name: str):
        """The value of one of the run's labels (KeyError if it has none of that name)."""
        return dict(self.labels)[name]


@dataclasses.dataclass(frozen=True)
class RunOutcome:
    """norms (12,); trace, when kept: time_s (M,), commanded v_cmd (M, 2) and actual v (M, 2) at the MPC step;
    result, when kept: the whole RolloutResult (figures and recordings of the validation's paper nodes)."""

    run: Run
    fell: bool
    fall_time_s: float | None
    norms: np.ndarray
    composite: float
    wall_s: float
    trace: dict | None
    result: RolloutResult | None = None
    estimate_errors: dict | None = None


def simulate(run: Run) -> RunOutcome:
    """One paired run and its norms (worker function)."""
    profile = resolve(run.profile, run.duration_s) if run.profile is not None else None
    command = run.command if profile is None else tuple(profile(0.0).tolist())
    if run.load_schedule is not None:
        q = run.load_schedule(np.array(command), 0.0)
    else:
        q = np.array(run.q) if run.schedule is None else run.schedule(np.array(command))
    result = rollout(params=run.params, q_diag=q, command_xy=command, duration_s=run.duration_s, seed=run.seed,
                     q_schedule=run.schedule, profile=profile, load_schedule=run.load_schedule,
                     oracle_load=run.oracle_load, estimate_load=True if run.keep_load else None)
    planned = round(result.planned_duration_s / run.params.mpc.step_s)
    norms = held_norms(result.mpc_state, result.mpc_reference, planned)
    trace = None
    if run.keep_trace:
        trace = {"time_s": result.mpc_time_s.copy(), "v_cmd": result.mpc_reference[:, 9:11].copy(),
                 "v": result.mpc_state[:, 9:11].copy()}
    if run.keep_load:
        trace = {**(trace or {}), "tick_time_s": result.time_s.copy(), "payload_kg": result.payload_kg.copy(),
                 "load_estimate_kg": result.load_estimate_kg.copy()}
    errors = None
    if result.estimated_state is not None:     # under estimation.mode estimator: the estimate's own errors
        e = estimate_errors(result, run.params)
        errors = {"est_v_rms": e["estimate_velocity_rms_mps"], "est_h_rms": e["estimate_height_rms_m"]}
    return RunOutcome(run, bool(result.fell), result.fall_time_s, norms, composite_norm(norms), result.wall_s, trace,
                      result if run.keep_result else None, errors)


def run_all(runs: list[Run], spec: ExecutorSpec, *, log: Callable[[str], None] = print, name: str = "runs"
            ) -> list[RunOutcome]:
    """Simulate every run on spec's executor (quad.parallel.executor_spec: the collection's, with the
    stage's workers); outcomes in the order of runs, the same for any executor."""
    outcomes: dict[int, RunOutcome] = {}

    def done(i: int, outcome: RunOutcome) -> None:
        outcomes[i] = outcome
        if len(outcomes) % max(1, len(runs) // 10) == 0 or len(outcomes) == len(runs):
            log(f"{name}: {len(outcomes)}/{len(runs)} rollouts")

    with ray_session(spec):
        run_tasks(simulate, runs, spec, done)
    return [outcomes[i] for i in range(len(runs))]


def table(outcomes: list[RunOutcome]) -> pl.DataFrame:
    """One row per run: its labels, method, seed, fall, norms (e_*) and composite (and, for a run under
    the estimator, est_v_rms and est_h_rms: quad.sim.summary.estimate_errors). No wall time: the
    table is a cached DVC output, the same bytes on every run (the outcomes keep wall_s for benches)."""
    rows = []
    for o in outcomes:
        row = dict(o.run.labels)
        row.update(method=o.run.method, seed_index=o.run.seed_index, fell=o.fell, fall_time_s=o.fall_time_s)
        row.update({f"e_{n}": float(v) for n, v in zip(STATE_NAMES, o.norms, strict=True)})
        row.update(e_composite=o.composite)
        if o.estimate_errors is not None:       # absent under truth: the tables keep their columns
            row.update(o.estimate_errors)
        rows.append(row)
    return rows_frame(rows)


def rows_frame(rows: list[dict]) -> pl.DataFrame:
    """A frame of result rows, every row read for the types (a first fall after row 100 is a float
    among Nones) and fall_time_s always Float64 (null when the run did not fall)."""
    return pl.DataFrame(rows, infer_schema_length=None, schema_overrides={"fall_time_s": pl.Float64})


def compare(frame: pl.DataFrame, groups: list[str], baseline: str, method: str = OPTIMISED) -> pl.DataFrame:
    """Per group: mean composite of method and baseline, falls of each, and the paired per-seed
    composite difference (baseline - method) and reduction (%) with their bootstrap CIs
    (positive: method better). Columns: groups, method, baseline, seeds, composite_method,
    composite_baseline, falls_method, falls_baseline, diff(_lo, _hi), reduction_pct, reduction_lo/hi
    (the same for every method: frames of several methods concatenate)."""
    return compare_all(frame, groups, [method], [baseline])


def compare_all(frame: pl.DataFrame, groups: list[str], methods: list[str], baselines: list[str]) -> pl.DataFrame:
    """:func:`compare` of every method against every baseline: one row per (group, method, baseline),
    in the order of the groups' first appearance, then methods, then baselines."""
    keys = frame.select(groups).unique(maintain_order=True)
    rows = []
    for key in keys.iter_rows(named=True):
        at = frame
        for col, value in key.items():
            at = at.filter(pl.col(col) == value)
        for method in methods:
            for baseline in baselines:
                rows.append({**key, **_paired(at, key, method, baseline)})
    return pl.DataFrame(rows)


def _paired(at: pl.DataFrame, key: dict, method: str, baseline: str) -> dict:
    m = at.filter(pl.col("method") == method).sort("seed_index")
    b = at.filter(pl.col("method") == baseline).sort("seed_index")
    if m["seed_index"].to_list() != b["seed_index"].to_list():
        raise ValueError(f"{key}: {method} and {baseline} ran on different seeds (not paired)")
    cm, cb = m["e_composite"].to_numpy(), b["e_composite"].to_numpy()
    diff = stats.node_ci(cb - cm)
    red = stats.node_ci(stats.reduction_pct(cb, cm))
    return {"method": method, "baseline": baseline, "seeds": int(cm.size),
            "composite_method": float(cm.mean()), "composite_baseline": float(cb.mean()),
            "falls_method": int(m["fell"].sum()), "falls_baseline": int(b["fell"].sum()),
            "diff": float(diff.mean[0]), "diff_lo": float(diff.lo[0]), "diff_hi": float(diff.hi[0]),
            "reduction_pct": float(red.mean[0]), "reduction_lo": float(red.lo[0]), "reduction_hi": float(red.hi[0])}


def markdown(cmp: pl.DataFrame, groups: list[str]) -> str:
    """A Markdown table of :func:`compare_all`'s rows (one per group, method and baseline)."""
    head = [*groups, "method", "baseline", "composite method", "composite baseline", "reduction % [95 % CI]",
            "falls method/baseline", "seeds"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in cmp.iter_rows(named=True):
        cells = [_cell(r[g]) for g in groups]
        cells += [r["method"], r["baseline"], f"{r['composite_method']:.3f}", f"{r['composite_baseline']:.3f}",
                  f"{r['reduction_pct']:+.1f} [{r['reduction_lo']:+.1f}, {r['reduction_hi']:+.1f}]",
                  f"{r['falls_method']}/{r['falls_baseline']}", str(r["seeds"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cell(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def reductions_by_command(at: pl.DataFrame, method: str, baseline: str) -> np.ndarray:
    """Per-seed composite reductions (n_commands, n_seeds) of method against baseline, one row per (vx, vy)
    (stats.reduction_pct; the input of stats.grid_ci)."""
    rows = []
    for _, cmd in at.group_by(["vx", "vy"], maintain_order=True):
        m = cmd.filter(pl.col("method") == method).sort("seed_index")["e_composite"].to_numpy()
        b = cmd.filter(pl.col("method") == baseline).sort("seed_index")["e_composite"].to_numpy()
        rows.append(stats.reduction_pct(b, m))
    return np.array(rows)
