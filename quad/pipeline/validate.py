"""Stage `validate` (§IV-F): the optimised Q against hand-tuned Q, in closed-loop simulation.

Methods, all from identical initial conditions (the same standing start, the same seed):

- ``optimised``: the Q schedule of the optimise stage (quad.pipeline.optimise.QSchedule). Under
  a constant command the schedule gives one Q, so each rollout runs that Q throughout (settling
  included);
- each name in validate.baselines (mpc.q_sets): ``manual`` is Table II's, the paper's baseline;
  ``reference`` the project's own hand-tuned Q, a stronger baseline;
- at the paper's two commands only, ``paper_fcnn``: the FCNN Q the paper printed (Tables II and
  IV, eq. 6 order) run in this simulator, to separate "their Q" from "our tuning".

Commands: every grid node of the optimise table, and the paper's nodes (validate.paper_nodes_*).
Norms are those of the dataset (quad.pipeline.dataset.held_norms over the MPC-step samples,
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
import math
from pathlib import Path

import numpy as np
import polars as pl

from quad.config import STATE_NAMES, Params, q_from_set
from quad.metrics import COMPOSITE_ELEMENTS, composite_norm
from quad.parallel import ExecutorSpec, run_tasks
from quad.pipeline.collect import Q_COLUMNS
from quad.pipeline.dataset import NORM_COLUMNS, desired_state, held_norms
from quad.pipeline.optimise import QSchedule
from quad.pipeline.surrogate import Surrogate
from quad.sim.rollout import RolloutResult, rollout

OPTIMISED = "optimised"
PAPER_FCNN = "paper_fcnn"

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


@dataclasses.dataclass(frozen=True)
class Job:
    """One validation rollout. keep: return the whole RolloutResult (paper nodes: figures, .rrd)."""

    params: Params
    method: str
    q: tuple[float, ...]
    command: tuple[float, float]
    paper_node: bool
    keep: bool


@dataclasses.dataclass(frozen=True)
class Outcome:
    job: Job
    fell: bool
    fall_time_s: float | None
    norms: np.ndarray  # (12,)
    composite: float
    result: RolloutResult | None


def simulate(job: Job) -> Outcome:
    """Run one validation rollout and its norms (worker function)."""
    p = job.params
    result = rollout(params=p, q_diag=np.array(job.q), command_xy=job.command, duration_s=p.validate.duration_s,
                     seed=p.collect.seed)
    planned = round(result.planned_duration_s / p.mpc.step_s)
    norms = held_norms(result.mpc_state, result.mpc_reference, planned)
    return Outcome(job, bool(result.fell), result.fall_time_s, norms, composite_norm(norms),
                   result if job.keep else None)


def paper_node_commands(params: Params) -> list[tuple[float, float]]:
    v = params.validate
    return [(float(x), float(y)) for x, y in zip(v.paper_nodes_vx_mps, v.paper_nodes_vy_mps, strict=True)]


def jobs_for(params: Params, optimised: pl.DataFrame) -> list[Job]:
    """Every validation rollout: grid nodes x methods, then the paper's nodes x methods (+ paper_fcnn)."""
    schedule = QSchedule(optimised)
    methods = {name: tuple(q_from_set(params, name)) for name in params.validate.baselines}
    jobs = []
    for vx, vy in optimised.select("node_vx", "node_vy").iter_rows():
        command = (float(vx), float(vy))
        jobs.append(Job(params, OPTIMISED, tuple(schedule(np.array(command)).tolist()), command, False, False))
        jobs.extend(Job(params, name, q, command, False, False) for name, q in methods.items())
    for command in paper_node_commands(params):
        jobs.append(Job(params, OPTIMISED, tuple(schedule(np.array(command)).tolist()), command, True, True))
        jobs.extend(Job(params, name, q, command, True, True) for name, q in methods.items())
        paper = PAPER.get(_key(command))
        if paper is not None:
            jobs.append(Job(params, PAPER_FCNN, tuple(float(v) for v in paper["fcnn_q"]), command, True, False))
    return jobs


def _key(command: tuple[float, float]) -> tuple[float, float]:
    return (round(command[0], 6) + 0.0, round(command[1], 6) + 0.0)


def run_validation(params: Params, optimised: pl.DataFrame, model: Surrogate, *, log=print
                   ) -> tuple[pl.DataFrame, list[Outcome]]:
    """Simulate every job; (table of all rollouts, outcomes of the paper's nodes)."""
    jobs = jobs_for(params, optimised)
    outcomes: dict[int, Outcome] = {}

    def done(i: int, outcome: Outcome) -> None:
        outcomes[i] = outcome
        if len(outcomes) % max(1, len(jobs) // 10) == 0 or len(outcomes) == len(jobs):
            log(f"validate: {len(outcomes)}/{len(jobs)} rollouts")

    run_tasks(simulate, jobs, ExecutorSpec(kind="local", workers=params.validate.workers), done)
    ordered = [outcomes[i] for i in range(len(jobs))]
    inputs = np.array([[*o.job.q, *desired_state(params, *o.job.command)] for o in ordered])
    predicted = model.predict(inputs)
    rows = []
    for o, pred in zip(ordered, predicted, strict=True):
        row = {"node_vx": o.job.command[0], "node_vy": o.job.command[1], "method": o.job.method,
               "paper_node": o.job.paper_node, "fell": o.fell, "fall_time_s": o.fall_time_s}
        row.update(dict(zip(Q_COLUMNS, o.job.q, strict=True)))
        row.update(dict(zip(NORM_COLUMNS[:12], o.norms.tolist(), strict=True)))
        row["e_composite"] = o.composite
        row["pred_e_composite"] = float(pred[-1])
        rows.append(row)
    return pl.DataFrame(rows), [o for o in ordered if o.job.keep]


# ----------------------------------------------------------------------------- summaries


def reduction_pct(baseline: float, optimised: float) -> float:
    """Composite reduction of optimised against baseline, in % (positive: optimised is better)."""
    return 100.0 * (baseline - optimised) / baseline if baseline > 0 else math.nan


def grid_comparison(table: pl.DataFrame, baseline: str) -> pl.DataFrame:
    """Per grid node: composite of optimised and of a baseline, falls, and the reduction in %."""
    grid = table.filter(~pl.col("paper_node"))
    opt = grid.filter(pl.col("method") == OPTIMISED).select(
        "node_vx", "node_vy", pl.col("e_composite").alias("optimised"), pl.col("fell").alias("optimised_fell"))
    base = grid.filter(pl.col("method") == baseline).select(
        "node_vx", "node_vy", pl.col("e_composite").alias("baseline"), pl.col("fell").alias("baseline_fell"))
    both = opt.join(base, on=["node_vx", "node_vy"], how="inner").sort("node_vx", "node_vy")
    return both.with_columns((100.0 * (pl.col("baseline") - pl.col("optimised")) / pl.col("baseline"))
                             .alias("reduction_pct"))


def metrics(params: Params, table: pl.DataFrame) -> dict:
    """DVC metrics: reductions at the paper's nodes and over the grid, falls, network error."""
    out: dict = {"paper_nodes": {}, "grid": {}, "falls": {}, "network": {}}
    paper = table.filter(pl.col("paper_node"))
    for command in paper_node_commands(params):
        at = paper.filter((pl.col("node_vx") == command[0]) & (pl.col("node_vy") == command[1]))
        comp = dict(zip(at["method"].to_list(), at["e_composite"].to_list(), strict=True))
        entry = {f"composite_{m}": c for m, c in comp.items()}
        for name in params.validate.baselines:
            entry[f"reduction_vs_{name}_pct"] = reduction_pct(comp[name], comp[OPTIMISED])
        ref = PAPER.get(_key(command))
        if ref is not None:
            entry["paper_reduction_pct"] = ref["reduction_pct"]
        out["paper_nodes"][f"vx{command[0]:+.2f}_vy{command[1]:+.2f}"] = entry
    grid = table.filter(~pl.col("paper_node"))
    out["grid"]["nodes"] = grid.filter(pl.col("method") == OPTIMISED).height
    for name in params.validate.baselines:
        cmp = grid_comparison(table, name)
        r = cmp["reduction_pct"].to_numpy()
        out["grid"][f"reduction_vs_{name}_pct_mean"] = float(np.mean(r))
        out["grid"][f"reduction_vs_{name}_pct_median"] = float(np.median(r))
        out["grid"][f"nodes_better_than_{name}"] = int(np.sum(r > 0))
        out["grid"][f"composite_{name}_mean"] = float(cmp["baseline"].mean())
    out["grid"]["composite_optimised_mean"] = float(grid.filter(pl.col("method") == OPTIMISED)["e_composite"].mean())
    for method in grid["method"].unique(maintain_order=True).to_list():
        out["falls"][method] = int(grid.filter((pl.col("method") == method) & pl.col("fell")).height)
    sim, pred = grid["e_composite"].to_numpy(), grid["pred_e_composite"].to_numpy()
    out["network"]["composite_mae"] = float(np.mean(np.abs(pred - sim)))
    out["network"]["composite_rel_error_median_pct"] = float(np.median(np.abs(pred - sim) / sim) * 100.0)
    out["network"]["composite_r2"] = float(1.0 - np.sum((pred - sim) ** 2) / np.sum((sim - sim.mean()) ** 2))
    opt = grid.filter(pl.col("method") == OPTIMISED)
    out["network"]["optimised_composite_mae"] = float(
        np.mean(np.abs(opt["pred_e_composite"].to_numpy() - opt["e_composite"].to_numpy())))
    return out


# ----------------------------------------------------------------------------- report


def _fmt(value: float, digits: int = 2) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _table_norms(row: dict) -> list[float]:
    """The 10 composite norms of a table row, in the order of Tables III/V."""
    return [row[f"e_{name}"] for name in COMPOSITE_ELEMENTS]


def report(params: Params, table: pl.DataFrame, m: dict, figures: dict[str, str]) -> str:
    """validation.md: Tables II-V analogues beside the paper's numbers, grid summary, figures."""
    lines = ["# Validation: network-tuned Q against hand-tuned Q", "",
             "Written by `dvc repro validate` (quad/pipeline/validate.py); every number here is simulated by this",
             f"run: {params.validate.duration_s} s rollouts (rounded to whole gait cycles), stance controller "
             f"`{params.control.stance}`, the same standing start for every method. Norms: L2 over the MPC-step",
             "samples (quad.metrics); a fall holds its last error to the end of the window. `paper` rows are the",
             "paper's printed numbers (Raisim, its own robot model); `paper_fcnn` is the paper's FCNN Q run here.", ""]
    paper = table.filter(pl.col("paper_node"))
    for command in paper_node_commands(params):
        at = {r["method"]: r for r in paper.filter((pl.col("node_vx") == command[0])
                                                   & (pl.col("node_vy") == command[1])).iter_rows(named=True)}
        ref = PAPER.get(_key(command))
        q_table, e_table = ref["tables"] if ref else ("-", "-")
        title = f"V_x = {command[0]:.2f} m/s, V_y = {command[1]:.2f} m/s"
        lines += [f"## {title}", "", f"Q weights (the analogue of Table {q_table}; eq. 6 order)", "",
                  "| method | " + " | ".join(f"Q_{i + 1} ({n})" for i, n in enumerate(STATE_NAMES)) + " |",
                  "|---" * 13 + "|"]
        if ref:
            lines.append("| paper manual | " + " | ".join(_fmt(v) for v in ref["manual_q"]) + " |")
            lines.append("| paper FCNN | " + " | ".join(_fmt(v) for v in ref["fcnn_q"]) + " |")
        for method, row in at.items():
            if method != PAPER_FCNN:
                lines.append(f"| {method} (here) | " + " | ".join(_fmt(row[c]) for c in Q_COLUMNS) + " |")
        lines += ["", f"Error norms (the analogue of Table {e_table}; e_1 .. e_10 = height, linear velocity x y z, "
                  "orientation roll pitch yaw, angular velocity x y z)", "",
                  "| method | " + " | ".join(f"e_{i + 1} ({n})" for i, n in enumerate(COMPOSITE_ELEMENTS))
                  + " | composite | fell |", "|---" * 13 + "|"]
        if ref:
            lines.append("| paper manual | " + " | ".join(_fmt(v) for v in ref["manual_norms"])
                         + f" | {_fmt(ref['manual_composite'])} | no |")
            lines.append("| paper FCNN | " + " | ".join(_fmt(v) for v in ref["fcnn_norms"])
                         + f" | {_fmt(ref['fcnn_composite'])} | no |")
        for method, row in at.items():
            fell = f"at {row['fall_time_s']:.2f} s" if row["fell"] else "no"
            lines.append(f"| {method} (here) | " + " | ".join(_fmt(v) for v in _table_norms(row))
                         + f" | {_fmt(row['e_composite'])} | {fell} |")
        entry = m["paper_nodes"][f"vx{command[0]:+.2f}_vy{command[1]:+.2f}"]
        said = [f"{_fmt(entry[f'reduction_vs_{b}_pct'], 1)} % against `{b}`" for b in params.validate.baselines]
        lines += ["", "Composite reduction by the optimised Q: " + ", ".join(said)
                  + (f" (paper: {ref['reduction_pct']:.0f} % against its manual Q)." if ref else "."), ""]
        key = f"vx{command[0]:+.2f}_vy{command[1]:+.2f}"
        figs = [f"![{g[0]}]({figures[f'{key}/{g[0]}']})" for g in FIGURE_GROUPS if f"{key}/{g[0]}" in figures]
        if figs:
            numbers = ref["figures"] if ref else ()
            lines += [f"Error over time, manual vs optimised (the analogues of Figs. {', '.join(map(str, numbers))}):"
                      if numbers else "Error over time, manual vs optimised:", "", *figs, ""]
    g = m["grid"]
    lines += ["## Over the whole grid", "", f"{g['nodes']} velocity nodes, one rollout per node and method.", "",
              "| against | mean reduction | median reduction | nodes where optimised is better | "
              "mean composite (baseline) | mean composite (optimised) |", "|---|---|---|---|---|---|"]
    for name in params.validate.baselines:
        lines.append(f"| `{name}` | {_fmt(g[f'reduction_vs_{name}_pct_mean'], 1)} % | "
                     f"{_fmt(g[f'reduction_vs_{name}_pct_median'], 1)} % | {g[f'nodes_better_than_{name}']} / "
                     f"{g['nodes']} | {_fmt(g[f'composite_{name}_mean'])} | {_fmt(g['composite_optimised_mean'])} |")
    lines += ["", "Falls over the grid: " + ", ".join(f"`{k}` {v}" for k, v in m["falls"].items()) + ".", ""]
    for name in params.validate.baselines:
        if f"improvement/{name}" in figures:
            lines += [f"![composite reduction against {name}]({figures[f'improvement/{name}']})", ""]
    n = m["network"]
    lines += ["## The network on these simulations", "",
              f"Composite predicted vs simulated over all grid rollouts: MAE {_fmt(n['composite_mae'], 3)}, median "
              f"relative error {_fmt(n['composite_rel_error_median_pct'], 1)} %, R^2 {_fmt(n['composite_r2'], 3)}; "
              f"on the optimised Q alone: MAE {_fmt(n['optimised_composite_mae'], 3)}.", ""]
    return "\n".join(lines)


def plot_errors(outcomes: list[Outcome], command: tuple[float, float], methods: tuple[str, ...], group: tuple,
                path: str | Path) -> None:
    """Error (desired - actual) over time of one group of state elements, one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    title, names, unit = group
    fig, axes = plt.subplots(len(names), 1, figsize=(6.4, 1.2 + 1.6 * len(names)), dpi=110, sharex=True,
                             squeeze=False)
    styles = {OPTIMISED: "-", "manual": "--"}
    for o in outcomes:
        if o.job.command != command or o.job.method not in methods:
            continue
        r = o.result
        for ax, name in zip(axes[:, 0], names, strict=True):
            j = STATE_NAMES.index(name)
            ax.plot(r.time_s, r.reference[:, j] - r.state[:, j], styles.get(o.job.method, ":"), lw=1.0,
                    label=o.job.method)
    for ax, name in zip(axes[:, 0], names, strict=True):
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"{title}, V_x = {command[0]:.2f} m/s, V_y = {command[1]:.2f} m/s", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)


def improvement_frame(table: pl.DataFrame, baseline: str, optimised: pl.DataFrame) -> pl.DataFrame:
    """Per node (with ix, iy for quad.pipeline.grid.plot_heatmap): reduction_pct against a baseline."""
    cmp = grid_comparison(table, baseline)
    return optimised.select("node_vx", "node_vy", "ix", "iy").join(cmp, on=["node_vx", "node_vy"], how="left")
