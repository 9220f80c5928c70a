"""Stage `sensed_validate`: the study's verdict with the controller behind the sensor boundary.

The schedule to deploy (``robust_offset``: the robust_offset stage's) and the constant baselines of
sensed.validate.baselines, each run twice on the same paired seeds: under ``truth`` (the study as it
was) and under the ``estimator`` (estimation.mode: estimator with params.yaml's sensors and latency;
docs/estimation.md). Three sets of rollouts:

- ``conditions``: robust.validate's commands and its conditions (nominal and the disturbed ones of
  quad.methods.robust_conditions: twelve in all on the default params), sensed.validate.seeds seeds,
  robust.validate's duration and initial joint noise;
- ``tuned nodes``: each of the baselines' tuned nodes (quad.methods.baselines.nodes_for), nominal,
  sensed.validate.node_seeds seeds;
- ``latency``: under the estimator only, each latency of sensed.validate.latency_ms (each way),
  robust.validate's commands, nominal, sensed.validate.latency_seeds seeds.

Reported: per condition under the estimator, falls (Wilson 95 %) and the composite reduction against
each baseline (two-stage bootstrap CI over commands and seeds); each Q's cost of estimation (its
composite under the estimator against under truth, per seed, the same CI); the estimate's errors
(base velocity and height RMS, after the first gait cycle); per Q the first latency of the sweep at
which it falls.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import polars as pl

from quad.compare import stats
from quad.compare.paired_runs import Run, reductions_by_command, run_all, seed_of, table, with_noise
from quad.config import Params, q_from_set
from quad.methods.baselines import nodes_for
from quad.methods.robust_conditions import condition_runs, conditions
from quad.methods.robust_validate import ROBUST_OFFSET, commands, payload_offset_B_m
from quad.methods.robustness import wilson
from quad.parallel import executor_spec
from quad.store.load_q_table import LoadQSchedule
from quad.store.q_table import QSchedule

TRUTH, ESTIMATOR = "truth", "estimator"
ADAPTIVE = "adaptive"
"""The load schedule's method (adaptive_tune's Q over (command, load), on the online load estimate)."""
NODES = "tuned nodes"
LATENCY = "latency"


def in_mode(params: Params, mode: str, latency_ms: float | None = None) -> Params:
    """params with estimation.mode = mode and, if given, both delays latency_ms (each way)."""
    out = dataclasses.replace(params, estimation=dataclasses.replace(params.estimation, mode=mode))
    if latency_ms is not None:
        out = dataclasses.replace(out, latency=dataclasses.replace(out.latency, sensor_ms=latency_ms,
                                                                   motor_ms=latency_ms))
    return out


def _labelled(runs: list[Run], **labels) -> list[Run]:
    return [dataclasses.replace(r, labels=(*r.labels, *labels.items())) for r in runs]


def methods_of(params: Params, schedule: QSchedule, load_schedule: LoadQSchedule | None = None):
    """methods(command) for condition_runs: the schedule to deploy, the load schedule (if given),
    then the baselines."""
    fixed = [(b, {"q": tuple(q_from_set(params, b))}) for b in params.sensed.validate.baselines]
    by_load = [] if load_schedule is None else [(ADAPTIVE, {"load_schedule": load_schedule})]
    return lambda command: [(ROBUST_OFFSET, {"schedule": schedule}), *by_load, *fixed]


def runs_for(params: Params, schedule: QSchedule, load_schedule: LoadQSchedule | None = None) -> list[Run]:
    """Every rollout of the stage, in a fixed order: conditions (truth, then estimator), tuned nodes
    (the same), then the latency sweep."""
    v = params.sensed.validate
    methods = methods_of(params, schedule, load_schedule)
    runs: list[Run] = []
    for mode in (TRUTH, ESTIMATOR):
        p = in_mode(params, mode)
        runs += _labelled(condition_runs(p, commands(params), v.seeds, lambda j: seed_of(v.seed, j),
                                         lambda j: payload_offset_B_m(params, j), methods),
                          estimation=mode, latency_ms=None if mode == TRUTH else _each_way_ms(params))
    for mode in (TRUTH, ESTIMATOR):
        latency = None if mode == TRUTH else _each_way_ms(params)
        runs += _nominal_runs(in_mode(params, mode), nodes_for(params), v.node_seeds, methods,
                              condition=NODES, estimation=mode, latency_ms=latency)
    for ms in v.latency_ms:
        runs += _nominal_runs(in_mode(params, ESTIMATOR, ms), commands(params), v.latency_seeds, methods,
                              condition=f"{LATENCY} {ms:g} ms", estimation=ESTIMATOR, latency_ms=float(ms))
    return runs


def _nominal_runs(params: Params, commands_xy: list[tuple[float, float]], seeds: int, methods, *, condition: str,
                  **labels) -> list[Run]:
    """Every (command, seed, method) rollout without a disturbance, robust.validate's duration and
    joint noise, paired seeds of sensed.validate.seed; labels: condition, vx, vy, then ``labels``."""
    v, rv = params.sensed.validate, params.robust.validate
    base = with_noise(params, rv.initial_joint_noise_rad)
    runs = []
    for command in commands_xy:
        tags = (("condition", condition), ("vx", command[0]), ("vy", command[1]), *labels.items())
        for j in range(seeds):
            for method, how in methods(command):
                runs.append(Run(params=base, method=method, seed_index=j, seed=seed_of(v.seed, j),
                                duration_s=rv.duration_s, labels=tags, command=command, **how))
    return runs


def _each_way_ms(params: Params) -> float:
    """The default latency of params.yaml, each way (the mean of the two delays), ms."""
    return 0.5 * (params.latency.sensor_ms + params.latency.motor_ms)


def run_sensed_validate(params: Params, schedule: QSchedule, load_schedule: LoadQSchedule | None = None, *,
                        log=print) -> pl.DataFrame:
    """One row per rollout: condition, vx, vy, estimation, latency_ms, method, seed_index, fell, norms,
    composite, and under the estimator est_v_rms and est_h_rms."""
    spec = executor_spec(params.collect, params.sensed.validate.workers)
    return table(run_all(runs_for(params, schedule, load_schedule), spec, log=log, name="sensed_validate"))


def _methods(params: Params, runs: pl.DataFrame) -> list[str]:
    """The methods of the runs, in report order: the schedule to deploy, the load schedule if it ran, the baselines."""
    ran = set(runs["method"].unique().to_list())
    return [m for m in (ROBUST_OFFSET, ADAPTIVE, *params.sensed.validate.baselines) if m in ran]


def summary(params: Params, runs: pl.DataFrame) -> dict:
    """Per condition (robust.validate's, then the tuned nodes): under the estimator each method's falls,
    Wilson CI and reduction against each baseline; each method's cost of estimation; the estimate's
    errors. Then ``latency``: per method and latency, falls and mean composite, and the first
    latency with a fall."""
    v = params.sensed.validate
    names = [name for name, _ in conditions(params)] + [NODES]
    methods = _methods(params, runs)
    out: dict = {"methods": methods, "conditions": {}, "latency": {}}
    for name in names:
        at = runs.filter(pl.col("condition") == name)
        est = at.filter(pl.col("estimation") == ESTIMATOR)
        entry: dict = {"falls": {}, "falls_truth": {}, "runs": {}, "fall_rate_ci": {}, "reduction_pct": {},
                       "estimation_cost_pct": {}}
        for m in methods:
            mine = est.filter(pl.col("method") == m)
            fell = mine["fell"].to_numpy()
            entry["falls"][m], entry["runs"][m] = int(fell.sum()), int(fell.size)
            entry["falls_truth"][m] = int(at.filter((pl.col("estimation") == TRUTH) & (pl.col("method") == m))
                                          ["fell"].sum())
            entry["fall_rate_ci"][m] = list(wilson(int(fell.sum()), fell.size))
            for b in v.baselines:
                if m != b:
                    ci = stats.grid_ci(reductions_by_command(est, m, b))
                    entry["reduction_pct"].setdefault(m, {})[f"vs_{b}"] = [float(ci.mean), float(ci.lo), float(ci.hi)]
            ci = stats.grid_ci(_estimation_cost(at, m))
            entry["estimation_cost_pct"][m] = [float(ci.mean), float(ci.lo), float(ci.hi)]
        for column in ("est_v_rms", "est_h_rms"):      # null where a rollout fell within its first cycle
            values = est[column].drop_nulls()
            entry[f"{column}_max"] = float(values.max()) if values.len() else None
            entry[f"{column}_mean"] = float(values.mean()) if values.len() else None
        out["conditions"][name] = entry
    for m in methods:
        per: dict = {}
        first = None
        for ms in v.latency_ms:
            at = runs.filter((pl.col("condition") == f"{LATENCY} {ms:g} ms") & (pl.col("method") == m))
            falls = int(at["fell"].sum())
            per[f"{ms:g}"] = {"falls": falls, "runs": at.height, "composite": float(at["e_composite"].mean())}
            if falls and first is None:
                first = float(ms)
        out["latency"][m] = {"by_latency_ms": per, "first_fall_ms": first}
    return out


def _estimation_cost(at: pl.DataFrame, method: str) -> np.ndarray:
    """Per command, per seed: how much worse method's composite is under the estimator than under
    truth, % (n_commands, n_seeds): minus stats.reduction_pct(truth, estimator)."""
    rows = []
    for _, cmd in at.group_by(["vx", "vy"], maintain_order=True):
        mine = cmd.filter(pl.col("method") == method)
        truth = mine.filter(pl.col("estimation") == TRUTH).sort("seed_index")["e_composite"].to_numpy()
        est = mine.filter(pl.col("estimation") == ESTIMATOR).sort("seed_index")["e_composite"].to_numpy()
        rows.append(-stats.reduction_pct(truth, est))
    return np.array(rows)


def verdict(params: Params, m: dict) -> dict:
    """Whether the schedule to deploy beats the first baseline under the estimator with its CI above 0
    in every condition (nominal included), the conditions where it does not, its falls per condition,
    and each method's first latency of the sweep with a fall."""
    base = params.sensed.validate.baselines[0]
    names = [name for name, _ in conditions(params)]
    below = [n for n in names if m["conditions"][n]["reduction_pct"][ROBUST_OFFSET][f"vs_{base}"][1] <= 0]
    falls = {n: m["conditions"][n]["falls"][ROBUST_OFFSET] for n in names if m["conditions"][n]["falls"][ROBUST_OFFSET]}
    return {"baseline": base, "ci_above_zero_everywhere": not below, "conditions_not_above_zero": below,
            "falls": falls, "first_fall_latency_ms": {k: e["first_fall_ms"] for k, e in m["latency"].items()}}


def report(params: Params, m: dict, overall: dict) -> str:
    """The stage's Markdown: the verdict, then per condition falls, reductions, costs and errors, then the sweep."""
    v, rv = params.sensed.validate, params.robust.validate
    every = m["methods"]
    sensor_ticks, motor_ticks = params.latency_ticks()
    lines = ["# The study behind the sensor boundary", "",
             f"Each Q under truth and under the estimator (sensors and latency of params.yaml: "
             f"{params.latency.sensor_ms:g} ms to the controller, {params.latency.motor_ms:g} ms to the motors, "
             f"served as {sensor_ticks} and {motor_ticks} ticks) on the same paired seeds: "
             f"{len(commands(params))} commands x {v.seeds} seeds per condition, {rv.duration_s:g} s rollouts; "
             f"{len(nodes_for(params))} tuned nodes x {v.node_seeds} seeds, nominal. Reduction: per-seed (baseline - "
             "method) / baseline composite under the estimator, mean [95 % CI] over commands and seeds. Cost of "
             "estimation: per-seed (estimator - truth) / truth composite of the same Q, % (positive: worse).", "",
             "## Verdict", "",
             f"- `{ROBUST_OFFSET}` against `{overall['baseline']}` under the estimator, CI above 0 in all "
             f"{len(conditions(params))} conditions (nominal included): "
             f"**{'yes' if overall['ci_above_zero_everywhere'] else 'no'}**"
             + ("" if overall["ci_above_zero_everywhere"] else
                f" (not in: {', '.join(overall['conditions_not_above_zero'])})"),
             f"- falls of `{ROBUST_OFFSET}` under the estimator: "
             + (", ".join(f"{k} {n}" for k, n in overall["falls"].items()) or "none"),
             "- the first latency of the sweep at which each Q falls: "
             + ", ".join(f"`{k}` {_first_fall(ms, max(v.latency_ms))}"
                         for k, ms in overall["first_fall_latency_ms"].items()), "",
             "## Per condition, under the estimator", "",
             "| condition | " + " | ".join(f"falls {k} (truth)" for k in every) + " | "
             + " | ".join(f"{k} vs {b} %" for k in every for b in v.baselines if k != b) + " | "
             + " | ".join(f"cost {k} %" for k in every)
             + " | est. v RMS mean / max m/s | est. height RMS mean / max mm |",
             "|" + "---|" * (1 + 2 * len(every) + sum(1 for k in every for b in v.baselines if k != b) + 2)]
    for name, e in m["conditions"].items():
        cells = [f"{e['falls'][k]}/{e['runs'][k]} ({e['falls_truth'][k]})" for k in every]
        cells += [_ci(e["reduction_pct"][k][f"vs_{b}"]) for k in every for b in v.baselines if k != b]
        cells += [_ci(e["estimation_cost_pct"][k]) for k in every]
        cells += [_pair(e["est_v_rms_mean"], e["est_v_rms_max"], 1.0, 3),
                  _pair(e["est_h_rms_mean"], e["est_h_rms_max"], 1e3, 1)]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "## Latency sweep (each way; nominal, under the estimator)", "",
              "| latency ms | " + " | ".join(f"{k}: falls, composite" for k in every) + " |",
              "|" + "---|" * (1 + len(every))]
    for ms in v.latency_ms:
        cells = []
        for k in every:
            e = m["latency"][k]["by_latency_ms"][f"{ms:g}"]
            cells.append(f"{e['falls']}/{e['runs']}, {e['composite']:.3f}")
        lines.append(f"| {ms:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _pair(mean: float | None, worst: float | None, scale: float, digits: int) -> str:
    """'mean / worst' scaled, or '-' where no rollout gave one."""
    return "-" if mean is None else f"{scale * mean:.{digits}f} / {scale * worst:.{digits}f}"


def _first_fall(ms: float | None, highest_ms: float) -> str:
    return f"none up to {highest_ms:g} ms" if ms is None else f"{ms:g} ms"


def _ci(c: list[float]) -> str:
    return f"{c[0]:+.1f} [{c[1]:+.1f}, {c[2]:+.1f}]"


def latency_plot(m: dict) -> pl.DataFrame:
    """The DVC plot's rows: latency_ms, method, falls, rollouts, composite (nominal, under the estimator)."""
    rows = [{"latency_ms": float(ms), "method": k, "falls": e["falls"], "rollouts": e["runs"],
             "composite": e["composite"]}
            for k, per in m["latency"].items() for ms, e in per["by_latency_ms"].items()]
    return pl.DataFrame(rows)
