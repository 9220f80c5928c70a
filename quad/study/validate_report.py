"""validation.md (quad.study.validate's numbers as Markdown) and the error-over-time figures.

Opens with the verdict table (every method: composite at the paper's nodes with 95 % CIs, reduction
against manual, grid mean reduction with CI, nodes significantly better / worse than each baseline and
than the best tuner at that node, rollouts used), then a paragraph generated from those numbers, then
the analogues of Tables II-V (all ten per-element norms as mean [95 % CI] over the validation seeds).
"""

from __future__ import annotations

import math
from pathlib import Path

import polars as pl

from quad.columns import Q_COLUMNS
from quad.compare import stats
from quad.compare.paired_runs import RunOutcome
from quad.config import STATE_NAMES, Params
from quad.metrics import COMPOSITE_ELEMENTS
from quad.study.validate import (
    BEST_TUNER,
    FIGURE_GROUPS,
    OPTIMISED,
    PAPER,
    PAPER_FCNN,
    _key,
    node_key,
    paper_node_commands,
)


def _fmt(value, digits: int = 2) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _ci(mean, lo, hi, digits: int = 2) -> str:
    return "-" if mean is None else f"{_fmt(mean, digits)} [{_fmt(lo, digits)}, {_fmt(hi, digits)}]"


def _counts(g: dict | None) -> str:
    if not g or not g.get("nodes"):
        return "-"
    return f"{g['nodes_above']} / {g['nodes_below']} of {g['nodes']}"


def verdict_table(params: Params, m: dict) -> list[str]:
    """Method x (composite at the paper's nodes, reductions, node counts, rollouts)."""
    keys = [node_key(c) for c in paper_node_commands(params)]
    bases = list(params.validate.baselines)
    has_tuners = any("vs_" + BEST_TUNER in e["grid"] for e in m["methods"].values())
    against = [*bases, *([BEST_TUNER] if has_tuners else [])]
    head = (["method"] + [f"composite {k}" for k in keys] + [f"vs manual {k}" for k in keys if "manual" in bases]
            + [f"grid mean vs {b}" for b in bases] + [f"better / worse than {b}" for b in against] + ["rollouts"])
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for method, e in m["methods"].items():
        cells = [f"`{method}`"]
        for k in keys:
            n = e["paper_nodes"].get(k)
            cells.append(_ci(n["composite"], n["composite_lo"], n["composite_hi"]) if n else "-")
        if "manual" in bases:
            for k in keys:
                n = e["paper_nodes"].get(k, {})
                cells.append(_ci(n.get("reduction_vs_manual_pct"), n.get("reduction_vs_manual_lo"),
                                 n.get("reduction_vs_manual_hi"), 1) + (" %" if "reduction_vs_manual_pct" in n else ""))
        for b in bases:
            g = e["grid"].get(f"vs_{b}")
            cells.append(f"{_ci(g['mean_pct'], g['lo_pct'], g['hi_pct'], 1)} %" if g and g.get("nodes") else "-")
        for b in against:
            cells.append(_counts(e["grid"].get(f"vs_{b}")))
        cells.append("-" if e.get("rollouts") is None else f"{e['rollouts']:,}")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def verdict_paragraph(m: dict) -> str:
    """What the numbers say about the network against tuning each node directly."""
    opt = m["methods"].get(OPTIMISED)
    if opt is None:
        return ""
    g = opt["grid"].get(f"vs_{BEST_TUNER}")
    if not g or not g.get("nodes"):
        return ("No tuner was run (the baselines stage's table is empty), so this run does not say whether the "
                "network beats tuning each node directly.")
    if g["lo_pct"] > 0:
        word = "beats"
    elif g["hi_pct"] < 0:
        word = "loses to"
    else:
        word = "is not distinguishable from"
    return (f"At the {g['nodes']} nodes the tuners ran, the network's Q {word} the best tuner at each node: mean "
            f"composite reduction {_ci(g['mean_pct'], g['lo_pct'], g['hi_pct'], 1)} % (95 % CI over nodes and "
            f"seeds); significantly better at {g['nodes_above']} nodes, worse at {g['nodes_below']}, within the "
            f"noise at {g['nodes_straddling']}. The best tuner is chosen per node on these validation seeds, "
            "which favours it.")


def _norm_ci(rows: pl.DataFrame, column: str) -> str:
    ci = stats.node_ci(rows.sort("seed_index")[column].to_numpy())
    return _ci(float(ci.mean[0]), float(ci.lo[0]), float(ci.hi[0]))


def paper_node_section(params: Params, table: pl.DataFrame, m: dict, command: tuple[float, float],
                       figures: dict[str, str]) -> list[str]:
    at = table.filter(pl.col("paper_node") & (pl.col("node_vx") == command[0]) & (pl.col("node_vy") == command[1]))
    methods = at["method"].unique(maintain_order=True).to_list()
    ref = PAPER.get(_key(command))
    q_table, e_table = ref["tables"] if ref else ("-", "-")
    lines = [f"## V_x = {command[0]:.2f} m/s, V_y = {command[1]:.2f} m/s", "",
             f"Q weights (the analogue of Table {q_table}; eq. 6 order)", "",
             "| method | " + " | ".join(f"Q_{i + 1} ({n})" for i, n in enumerate(STATE_NAMES)) + " |",
             "|---" * 13 + "|"]
    if ref:
        lines.append("| paper manual | " + " | ".join(_fmt(v) for v in ref["manual_q"]) + " |")
        lines.append("| paper FCNN | " + " | ".join(_fmt(v) for v in ref["fcnn_q"]) + " |")
    for method in methods:
        if method != PAPER_FCNN:
            row = at.filter(pl.col("method") == method).row(0, named=True)
            lines.append(f"| {method} (here) | " + " | ".join(_fmt(row[c]) for c in Q_COLUMNS) + " |")
    lines += ["", f"Error norms (the analogue of Table {e_table}), mean [95 % CI] over the {params.validate.seeds} "
              "validation seeds; e_1 .. e_10 = height, linear velocity x y z, orientation roll pitch yaw, "
              "angular velocity x y z", "",
              "| method | " + " | ".join(f"e_{i + 1} ({n})" for i, n in enumerate(COMPOSITE_ELEMENTS))
              + " | composite | falls |", "|---" * 13 + "|"]
    if ref:
        lines.append("| paper manual | " + " | ".join(_fmt(v) for v in ref["manual_norms"])
                     + f" | {_fmt(ref['manual_composite'])} | 0 |")
        lines.append("| paper FCNN | " + " | ".join(_fmt(v) for v in ref["fcnn_norms"])
                     + f" | {_fmt(ref['fcnn_composite'])} | 0 |")
    for method in methods:
        rows = at.filter(pl.col("method") == method)
        lines.append(f"| {method} (here) | " + " | ".join(_norm_ci(rows, f"e_{n}") for n in COMPOSITE_ELEMENTS)
                     + f" | {_norm_ci(rows, 'e_composite')} | {int(rows['fell'].sum())} |")
    entry = m["paper_nodes"].get(node_key(command), {})
    said = [f"{_ci(*(entry[f'reduction_vs_{b}_{s}'] for s in ('pct', 'lo', 'hi')), 1)} % against `{b}`"
            for b in params.validate.baselines if f"reduction_vs_{b}_pct" in entry]
    lines += ["", "Composite reduction by the optimised Q (mean over seeds [95 % CI]): " + ", ".join(said)
              + (f" (paper: {ref['reduction_pct']:.0f} % against its manual Q)." if ref else "."), ""]
    key = node_key(command)
    figs = [f"![{g[0]}]({figures[f'{key}/{g[0]}']})" for g in FIGURE_GROUPS if f"{key}/{g[0]}" in figures]
    if figs:
        numbers = ref["figures"] if ref else ()
        lines += [(f"Error over time at validation seed 0, manual vs optimised (the analogues of Figs. "
                   f"{', '.join(map(str, numbers))}):") if numbers else "Error over time at seed 0:", "", *figs, ""]
    return lines


def report(params: Params, table: pl.DataFrame, m: dict, figures: dict[str, str]) -> str:
    """validation.md: the verdict, Tables II-V analogues with CIs, grid summary, figures, network error."""
    v = params.validate
    lines = ["# Validation: is the network worth it?", "",
             "Written by `dvc repro validate` (quad/study/validate.py); every number here is simulated by this",
              f"run: {v.duration_s} s rollouts (rounded to whole gait cycles), stance controller "
             f"`{params.control.stance}`, every method at every node over {v.seeds} seeds that differ only in the",
             "initial joint angles",
             f"(seeded normal noise, std {v.initial_joint_noise_rad} rad), paired by seed across methods. CIs are 95 %"
             " bootstrap intervals (quad/compare/stats.py): per node over seeds, over the grid resampling nodes and",
             "seeds. A tuner's Q is re-evaluated here on these fresh seeds; its own best-seen value (in the",
             "baselines table) is a maximum over noisy tries and is never reported as its result.", "",
             "## Verdict", "",
             "Composite error (mean [95 % CI]); reductions in % (positive: the method is better); "
             "`better / worse than X`: nodes whose CI of the reduction against X lies wholly above / below 0. "
             "`rollouts`: simulated to obtain the method's Q (the network's and `dataset_best`'s are the "
             "collection's, shared and counted once; hand-tuned Q: none counted).", "",
             *verdict_table(params, m), "", verdict_paragraph(m), ""]
    for command in paper_node_commands(params):
        lines += paper_node_section(params, table, m, command, figures)
    g = m["grid"]
    lines += ["## Over the whole grid", "", f"{g['nodes']} velocity nodes, {v.seeds} seeds per node and method.", "",
              "| against | mean reduction [95 % CI] | median node | CI above 0 | CI below 0 |", "|---|---|---|---|---|"]
    for name in v.baselines:
        mean = _ci(*(g[f"reduction_vs_{name}_pct_{s}"] for s in ("mean", "lo", "hi")), 1)
        lines.append(f"| `{name}` | {mean} % | "
                     f"{_fmt(g[f'reduction_vs_{name}_pct_median'], 1)} % | {g[f'nodes_better_than_{name}']} | "
                     f"{g[f'nodes_worse_than_{name}']} |")
    lines += ["", "Falls over the grid (rollouts): " + ", ".join(f"`{k}` {n}" for k, n in m["falls"].items()) + ".", ""]
    for name in v.baselines:
        if f"improvement/{name}" in figures:
            lines += [f"![composite reduction against {name}]({figures[f'improvement/{name}']})", ""]
    if "curves" in figures:
        lines += ["Best-so-far composite of the tuners (mean over nodes) against rollouts used; the network's Q at",
                  "the collection's total budget (quad/methods/baselines.py):", "",
                  f"![best so far]({figures['curves']})", ""]
    n = m["network"]
    lines += ["## The network on these simulations", "",
              f"Composite predicted vs simulated over all grid rollouts: MAE {_fmt(n['composite_mae'], 3)}, median "
              f"relative error {_fmt(n['composite_rel_error_median_pct'], 1)} %, R^2 {_fmt(n['composite_r2'], 3)}; "
              f"on the optimised Q alone: MAE {_fmt(n['optimised_composite_mae'], 3)}.", ""]
    return "\n".join(lines)


def plot_errors(outcomes: list[RunOutcome], command: tuple[float, float], methods: tuple[str, ...], group: tuple,
                path: str | Path) -> None:
    """Error (desired - actual) over time of one group of state elements, one line per method (seed 0)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    title, names, unit = group
    fig, axes = plt.subplots(len(names), 1, figsize=(6.4, 1.2 + 1.6 * len(names)), dpi=110, sharex=True,
                             squeeze=False)
    styles = {OPTIMISED: "-", "manual": "--"}
    for o in outcomes:
        if o.run.command != command or o.run.method not in methods:
            continue
        r = o.result
        for ax, name in zip(axes[:, 0], names, strict=True):
            j = STATE_NAMES.index(name)
            ax.plot(r.time_s, r.reference[:, j] - r.state[:, j], styles.get(o.run.method, ":"), lw=1.0,
                    label=o.run.method)
    for ax, name in zip(axes[:, 0], names, strict=True):
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"{title}, V_x = {command[0]:.2f} m/s, V_y = {command[1]:.2f} m/s", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)
