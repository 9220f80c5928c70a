"""Stage `validate` (§IV-F): the optimised Q against hand-tuned Q, in closed-loop simulation.

Every method is run at every node over ``validate.seeds`` rollouts that differ only in their initial
condition: seed k (k = 0 .. seeds - 1) adds seeded normal noise of std ``validate.initial_joint_noise_rad``
to the initial joint angles (the simulator's ``sim.initial_joint_noise_rad``, set for validation only;
the collection keeps its own). Seed k is the same for every method (paired), so differences are taken
per seed before averaging (quad.compare.stats gives the CIs). Methods:

- ``optimised``: the Q schedule of the optimise stage (quad.store.q_table.QSchedule). Under
  a constant command the schedule gives one Q, so each rollout runs that Q throughout (settling
  included);
- each name in validate.baselines (mpc.q_sets): ``manual`` is Table II's, the paper's baseline;
  ``reference`` the project's own hand-tuned Q, a stronger baseline;
- each tuner of the baselines stage (quad.methods.baselines), at the nodes it tuned: its chosen Q,
  re-evaluated here on the validation seeds (never its own best-seen value, which is optimistic);
- at the paper's two commands only, ``paper_fcnn``: the FCNN Q the paper printed (Tables II and
  IV, eq. 6 order) run in this simulator, to separate "their Q" from "our tuning".

Commands: every grid node of the optimise table, and the paper's nodes (validate.paper_nodes_*).
Norms are those of the dataset (quad.metrics.held_norms over the MPC-step samples,
a fall holds its last error to the end of the planned window), so simulated and predicted
norms compare. The network's prediction error is measured on these simulations (inputs never
seen in training: the optimised Q in particular).

Outputs: a table per (command, method) (``nodes.parquet``), the report ``validation.md`` with
the analogues of Tables II-V beside the paper's numbers, the analogues of Figs. 2-9 (error over
time, manual vs optimised), a map of composite improvement over the grid, DVC metrics, and
Rerun recordings of the paper's nodes (both methods).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
import polars as pl

from quad.columns import NORM_COLUMNS, Q_COLUMNS, desired_state
from quad.compare import stats
from quad.compare.paired_runs import Run, RunOutcome, rows_frame, run_all
from quad.config import Params, q_from_set
from quad.config.commands import check_stage_commands
from quad.parallel import executor_spec
from quad.sampling import derive_seed
from quad.store.q_table import QSchedule

OPTIMISED = "optimised"
REFINED = "refined"  # the refine stage's schedule (quad.methods.refine), evaluated like optimised
PAPER_FCNN = "paper_fcnn"
BEST_TUNER = "best_tuner"

PAPER_MANUAL_Q = (30, 30, 400, 70, 70, 50, 100, 100, 100, 7, 7, 1)
"""Table II's (and IV's) manual Q, printed beside ours (params.yaml's `manual` is the same, eq. 6 order)."""

PAPER: dict[tuple[float, float], dict] = {
    (0.7, 0.0): {"tables": ("II", "III"), "figures": (2, 3, 4, 5),
                 "manual_q": PAPER_MANUAL_Q,
                 "fcnn_q": (59.7, 52.1, 62.6, 25.2, 97.6, 53.4, 60.6, 95.0, 66.9, 28.9, 11.2, 55.6),
                 "manual_norms": (0.23, 1.94, 1.99, 1.06, 0.22, 1.08, 0.13, 1.76, 4.28, 1.07),
                 "fcnn_norms": (0.14, 3.86, 0.51, 1.13, 0.11, 0.97, 0.12, 1.08, 2.15, 0.93),
                 "manual_composite": 5.71, "fcnn_composite": 4.91, "reduction_pct": 14.0},
    (0.0, 0.2): {"tables": ("IV", "V"), "figures": (6, 7, 8, 9),
                 "manual_q": PAPER_MANUAL_Q,
                 "fcnn_q": (40.0, 37.9, 65.5, 16.6, 70.9, 51.9, 103.9, 27.7, 51.7, 6.6, 49.7, 50.7),
                 "manual_norms": (0.06, 1.02, 2.27, 0.43, 0.72, 0.17, 0.16, 1.79, 1.80, 1.67),
                 "fcnn_norms": (0.10, 0.52, 0.84, 0.27, 0.70, 0.19, 0.27, 1.66, 0.47, 0.54),
                 "manual_composite": 4.03, "fcnn_composite": 2.22, "reduction_pct": 45.0},
}
"""The paper's printed numbers at its two validation commands (Q in eq. 6 order; norms in the
order of Tables III/V: height, linear velocity, orientation, angular velocity)."""

FIGURE_GROUPS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ("Height error", ("pz",), "m"),
    ("Linear velocity error", ("vx", "vy", "vz"), "m/s"),
    ("Orientation error", ("roll", "pitch", "yaw"), "rad"),
    ("Angular velocity error", ("wx", "wy", "wz"), "rad/s"),
)
"""The four figures per paper node (Figs. 2-5 and 6-9), in the paper's order."""


def validation_seed(params: Params, k: int) -> int:
    """The simulator seed of validation seed k: a function of (validate.seed, k) only."""
    return derive_seed(params.validate.seed, k)


def validation_params(params: Params) -> Params:
    """params with the validation's initial-condition noise in sim (what a validation rollout runs)."""
    sim = dataclasses.replace(params.sim, initial_joint_noise_rad=params.validate.initial_joint_noise_rad)
    return dataclasses.replace(params, sim=sim)


def validation_run(params: Params, method: str, q: tuple[float, ...], command: tuple[float, float], *,
                   paper_node: bool = False, keep: bool = False, seed_index: int = 0) -> Run:
    """One validation rollout as a paired run (quad.compare.paired_runs): the validation's initial-condition
    noise and duration, the simulator seed of ``seed_index`` (the same k for every method). keep: return
    the whole RolloutResult (the paper's nodes at seed 0: figures and .rrd recordings)."""
    p = validation_params(params)
    return Run(params=p, method=method, seed_index=seed_index, seed=validation_seed(p, seed_index),
               duration_s=p.validate.duration_s, labels=(("paper_node", paper_node),), q=tuple(q), command=command,
               keep_result=keep)


def paper_node_commands(params: Params) -> list[tuple[float, float]]:
    check_stage_commands(params, "validate.paper_nodes")
    v = params.validate
    return [(float(x), float(y)) for x, y in zip(v.paper_nodes_vx_mps, v.paper_nodes_vy_mps, strict=True)]


def tuned_q(tuned: pl.DataFrame | None) -> dict[tuple[float, float], dict[str, tuple[float, ...]]]:
    """The baselines stage's table as {node: {tuner: Q (12,)}} (empty without one)."""
    out: dict[tuple[float, float], dict[str, tuple[float, ...]]] = {}
    if tuned is None:
        return out
    for row in tuned.iter_rows(named=True):
        out.setdefault(_key((row["node_vx"], row["node_vy"])), {})[row["tuner"]] = tuple(row[c] for c in Q_COLUMNS)
    return out


def _methods_at(params: Params, schedule: QSchedule, command: tuple[float, float],
                tuned: Mapping[tuple[float, float], Mapping[str, tuple[float, ...]]]) -> dict[str, tuple[float, ...]]:
    methods = {OPTIMISED: tuple(schedule(np.array(command)).tolist())}
    methods.update({name: tuple(q_from_set(params, name)) for name in params.validate.baselines})
    methods.update(tuned.get(_key(command), {}))
    return methods


def jobs_for(params: Params, optimised: pl.DataFrame, tuned: pl.DataFrame | None = None,
             refined: pl.DataFrame | None = None) -> list[Run]:
    """Every validation rollout: grid nodes x methods x seeds, then the paper's nodes x methods (+ paper_fcnn)
    x seeds. Methods at a node: optimised, validate.baselines, and the tuners that tuned that node."""
    schedule = QSchedule(optimised)
    by_node = tuned_q(tuned)
    if refined is not None:
        by_node = _with_refined(by_node, QSchedule(refined), optimised, params)
    seeds = range(params.validate.seeds)
    jobs = []
    for vx, vy in optimised.select("node_vx", "node_vy").iter_rows():
        command = (float(vx), float(vy))
        for name, q in _methods_at(params, schedule, command, by_node).items():
            jobs.extend(validation_run(params, name, q, command, seed_index=k) for k in seeds)
    for command in paper_node_commands(params):
        for name, q in _methods_at(params, schedule, command, by_node).items():
            jobs.extend(validation_run(params, name, q, command, paper_node=True, keep=k == 0, seed_index=k)
                        for k in seeds)
        paper = PAPER.get(_key(command))
        if paper is not None:
            q = tuple(float(v) for v in paper["fcnn_q"])
            jobs.extend(validation_run(params, PAPER_FCNN, q, command, paper_node=True, seed_index=k) for k in seeds)
    return jobs


def _with_refined(by_node: dict, refined: QSchedule, optimised: pl.DataFrame, params: Params) -> dict:
    """by_node with the refined schedule's Q at every grid node and paper node (method REFINED)."""
    out = {k: dict(v) for k, v in by_node.items()}
    commands = [(float(x), float(y)) for x, y in optimised.select("node_vx", "node_vy").iter_rows()]
    for command in commands + paper_node_commands(params):
        out.setdefault(_key(command), {})[REFINED] = tuple(refined(np.array(command)).tolist())
    return out


def _key(command: tuple[float, float]) -> tuple[float, float]:
    return (round(command[0], 6) + 0.0, round(command[1], 6) + 0.0)


def run_validation(params: Params, optimised: pl.DataFrame, model, *, tuned: pl.DataFrame | None = None,
                   refined: pl.DataFrame | None = None, log=print) -> tuple[pl.DataFrame, list[RunOutcome]]:
    """Simulate every job on the collection's executor (collect.executor, validate.workers); (table of
    all rollouts in job order, outcomes of the paper's nodes at seed 0): the same for any executor.
    model: anything with ``predict(inputs (n, 24)) -> (n, 13)`` (a Surrogate or an ensemble)."""
    jobs = jobs_for(params, optimised, tuned, refined)
    spec = executor_spec(params.collect, params.validate.workers)  # the collection's executor
    ordered = run_all(jobs, spec, log=log, name="validate")
    inputs = np.array([[*o.run.q, *desired_state(params, *o.run.command)] for o in ordered])
    predicted = model.predict(inputs)
    rows = []
    for o, pred in zip(ordered, predicted, strict=True):
        row = {"node_vx": o.run.command[0], "node_vy": o.run.command[1], "method": o.run.method,
               "paper_node": o.run.label("paper_node"), "seed_index": o.run.seed_index, "fell": o.fell,
               "fall_time_s": o.fall_time_s}
        row.update(dict(zip(Q_COLUMNS, o.run.q, strict=True)))
        row.update(dict(zip(NORM_COLUMNS[:12], o.norms.tolist(), strict=True)))
        row["e_composite"] = o.composite
        row["pred_e_composite"] = float(pred[-1])
        rows.append(row)
    frame = rows_frame(rows)
    return frame, [o for o in ordered if o.run.keep_result]


# ----------------------------------------------------------------------------- summaries


def node_key(command: tuple[float, float]) -> str:
    return f"vx{command[0]:+.2f}_vy{command[1]:+.2f}"


def composites(table: pl.DataFrame, method: str, *, paper_node: bool = False) -> pl.DataFrame:
    """One row per node of a method: node_vx, node_vy and the composite per seed as a list ``c`` (seed order)."""
    rows = table.filter((pl.col("method") == method) & (pl.col("paper_node") == paper_node))
    return (rows.sort("node_vx", "node_vy", "seed_index").group_by(["node_vx", "node_vy"], maintain_order=True)
            .agg(pl.col("e_composite").alias("c")))


def paired(table: pl.DataFrame, method: str, baseline: str, *, paper_node: bool = False) -> pl.DataFrame:
    """Nodes where both ran: node_vx, node_vy, method and baseline composites (n_nodes, n_seeds) as lists."""
    a = composites(table, method, paper_node=paper_node).rename({"c": "method"})
    b = composites(table, baseline, paper_node=paper_node).rename({"c": "baseline"})
    return a.join(b, on=["node_vx", "node_vy"], how="inner").sort("node_vx", "node_vy")


def _array(column: pl.Series) -> np.ndarray:
    return np.array(column.to_list(), dtype=float).reshape(len(column), -1)


def per_node_reduction(table: pl.DataFrame, method: str, baseline: str) -> pl.DataFrame:
    """Per grid node: the mean per-seed composite reduction (%) of method against baseline and its CI."""
    both = paired(table, method, baseline)
    if both.height == 0:
        return both.select("node_vx", "node_vy").with_columns(
            reduction_pct=pl.lit(None, pl.Float64), lo=pl.lit(None, pl.Float64), hi=pl.lit(None, pl.Float64))
    ci = stats.node_ci(stats.reduction_pct(_array(both["baseline"]), _array(both["method"])))
    return both.select("node_vx", "node_vy").with_columns(pl.Series("reduction_pct", ci.mean),
                                                          pl.Series("lo", ci.lo), pl.Series("hi", ci.hi))


def grid_reduction(table: pl.DataFrame, method: str, baseline: str) -> dict:
    """Over the grid nodes both ran: mean reduction (%) with its two-stage CI, node counts by CI sign."""
    both = paired(table, method, baseline)
    if both.height == 0:
        return {"nodes": 0}
    diff = stats.reduction_pct(_array(both["baseline"]), _array(both["method"]))
    g, counts = stats.grid_ci(diff), stats.ci_counts(stats.node_ci(diff))
    return {"nodes": both.height, "mean_pct": g.mean, "lo_pct": g.lo, "hi_pct": g.hi,
            "median_node_pct": float(np.median(diff.mean(axis=1))), "nodes_above": counts["above"],
            "nodes_below": counts["below"], "nodes_straddling": counts["straddling"]}


def best_tuner_table(table: pl.DataFrame, tuners: tuple[str, ...]) -> pl.DataFrame:
    """Per grid node, the tuner whose Q has the lowest mean validated composite there (rows of ``table``
    relabelled method ``best_tuner``; an empty frame without tuners). Chosen on the validation seeds: the
    strongest tuner comparator, so a method "better than the best tuner" is conservatively so."""
    rows = table.filter(pl.col("method").is_in(list(tuners)) & ~pl.col("paper_node"))
    if rows.height == 0:
        return rows
    means = rows.group_by("node_vx", "node_vy", "method").agg(pl.col("e_composite").mean().alias("m"))
    best = means.sort("m", "method").group_by("node_vx", "node_vy", maintain_order=True).first()
    pick = best.select("node_vx", "node_vy", "method")
    return rows.join(pick, on=["node_vx", "node_vy", "method"], how="inner").with_columns(
        pl.lit(BEST_TUNER).alias("method"))


def metrics(params: Params, table: pl.DataFrame, *, rollouts: Mapping[str, int] | None = None) -> dict:
    """DVC metrics. Per method: composite mean with CI at the paper's nodes, reduction against each baseline
    (and the best tuner) there and over the grid with CIs and node counts, falls, rollouts used; and the
    network's prediction error on the validation rollouts. rollouts: method -> rollouts it simulated to get
    its Q (shared data counted once)."""
    methods = table["method"].unique(maintain_order=True).to_list()
    tuners = tuple(m for m in methods if m not in (OPTIMISED, REFINED, PAPER_FCNN, *params.validate.baselines))
    full = pl.concat([table, best_tuner_table(table, tuners)]) if tuners else table
    against = (*params.validate.baselines, *((BEST_TUNER,) if tuners else ()))
    out: dict = {"seeds": params.validate.seeds, "initial_joint_noise_rad": params.validate.initial_joint_noise_rad,
                 "methods": {}, "paper_nodes": {}, "grid": {}, "falls": {}, "network": {}}
    for method in methods:
        entry: dict = {"rollouts": None if rollouts is None else rollouts.get(method), "paper_nodes": {}, "grid": {}}
        for command in paper_node_commands(params):
            at = full.filter(pl.col("paper_node") & (pl.col("node_vx") == command[0])
                             & (pl.col("node_vy") == command[1]))
            mine = at.filter(pl.col("method") == method).sort("seed_index")["e_composite"].to_numpy()
            if mine.size == 0:
                continue
            ci = stats.node_ci(mine)
            node = {"composite": float(ci.mean[0]), "composite_lo": float(ci.lo[0]), "composite_hi": float(ci.hi[0])}
            for base in params.validate.baselines:
                other = at.filter(pl.col("method") == base).sort("seed_index")["e_composite"].to_numpy()
                if method != base and other.size == mine.size:
                    r = stats.node_ci(stats.reduction_pct(other, mine))
                    node[f"reduction_vs_{base}_pct"] = float(r.mean[0])
                    node[f"reduction_vs_{base}_lo"] = float(r.lo[0])
                    node[f"reduction_vs_{base}_hi"] = float(r.hi[0])
            entry["paper_nodes"][node_key(command)] = node
        if method != PAPER_FCNN:
            for base in against:
                if base != method and not (base == BEST_TUNER and method in tuners):
                    entry["grid"][f"vs_{base}"] = grid_reduction(full, method, base)
        out["methods"][method] = entry
    grid = table.filter(~pl.col("paper_node"))
    opt = out["methods"].get(OPTIMISED, {})
    for key, node in opt.get("paper_nodes", {}).items():
        out["paper_nodes"][key] = {k: v for k, v in node.items()}
        ref = PAPER.get(_key(tuple(float(v) for v in key.replace("vx", "").split("_vy"))))
        if ref is not None:
            out["paper_nodes"][key]["paper_reduction_pct"] = ref["reduction_pct"]
    out["grid"]["nodes"] = composites(table, OPTIMISED).height
    for base in params.validate.baselines:
        g = opt.get("grid", {}).get(f"vs_{base}", {})
        out["grid"][f"reduction_vs_{base}_pct_mean"] = g.get("mean_pct")
        out["grid"][f"reduction_vs_{base}_pct_lo"] = g.get("lo_pct")
        out["grid"][f"reduction_vs_{base}_pct_hi"] = g.get("hi_pct")
        out["grid"][f"reduction_vs_{base}_pct_median"] = g.get("median_node_pct")
        out["grid"][f"nodes_better_than_{base}"] = g.get("nodes_above")
        out["grid"][f"nodes_worse_than_{base}"] = g.get("nodes_below")
    for method in methods:
        out["falls"][method] = int(grid.filter((pl.col("method") == method) & pl.col("fell")).height)
    sim, pred = grid["e_composite"].to_numpy(), grid["pred_e_composite"].to_numpy()
    out["network"]["composite_mae"] = float(np.mean(np.abs(pred - sim)))
    out["network"]["composite_rel_error_median_pct"] = float(np.median(np.abs(pred - sim) / sim) * 100.0)
    out["network"]["composite_r2"] = float(1.0 - np.sum((pred - sim) ** 2) / np.sum((sim - sim.mean()) ** 2))
    o = grid.filter(pl.col("method") == OPTIMISED)
    out["network"]["optimised_composite_mae"] = float(
        np.mean(np.abs(o["pred_e_composite"].to_numpy() - o["e_composite"].to_numpy())))
    return out


def improvement_frame(table: pl.DataFrame, baseline: str, optimised: pl.DataFrame,
                      method: str = OPTIMISED) -> pl.DataFrame:
    """Per node (with ix, iy for quad.study.grid.plot_heatmap): reduction_pct (mean over seeds) and its CI."""
    cmp = per_node_reduction(table, method, baseline)
    return optimised.select("node_vx", "node_vy", "ix", "iy").join(cmp, on=["node_vx", "node_vy"], how="left")
