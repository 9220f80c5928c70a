"""Stage `robustness`: the tuned Q against the baselines under disturbances the MPC does not model.

For each disturbance kind (payload, friction, push: quad.sim.disturbance), varied alone over its
levels in the robustness section (the other kinds off), at every command of robustness.commands_*
(the paper's two first): each Q schedule's Q at the command (the optimise stage's, ``optimised``,
always; those of robustness.schedules: ``refined``, the refine stage's, or a tuner's, log-Q
bilinear between its tuned nodes: quad.methods.schedules) and each baseline Q set, on the same
robustness.seeds seeds (paired: the same initial joint noise and, for pushes, the same direction
~ U[0, 360) deg; the push at sim.disturbance.push_time_s). Outputs: a row per rollout, a
comparison per (kind, level, command, schedule method, baseline) with bootstrap CIs over seeds, a
Markdown report, DVC metrics (per kind and level: fall rates per method, reductions per schedule
method and baseline) and a plot of the composite and the fall rate against the level, one line per
method.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from quad.compare import stats
from quad.compare.paired_runs import (
    Run,
    compare_all,
    markdown,
    run_all,
    seed_of,
    table,
    with_noise,
)
from quad.config import Params, q_from_set
from quad.config.commands import check_stage_commands
from quad.parallel import executor_spec
from quad.sim.disturbance import with_disturbance
from quad.store.q_table import QSchedule

KIND_FIELDS = {"payload_kg": "payload_kg", "friction_coefficient": "friction_coefficient",
               "push_impulse_Ns": "push_impulse_Ns"}
"""Disturbance kind (a robustness field of levels) -> the sim.disturbance field it sets."""

GROUPS = ["kind", "level", "vx", "vy"]


def levels(params: Params) -> list[tuple[str, float]]:
    """Every (kind, level) of the robustness section, in order."""
    r = params.robustness
    return [(kind, float(v)) for kind in KIND_FIELDS for v in getattr(r, kind)]


def commands(params: Params) -> list[tuple[float, float]]:
    check_stage_commands(params, "robustness.")
    r = params.robustness
    return [(float(x), float(y)) for x, y in zip(r.commands_vx_mps, r.commands_vy_mps, strict=True)]


def runs_for(params: Params, schedules: dict[str, QSchedule]) -> list[Run]:
    """Every (kind, level, command, method, seed) run (schedules: {method: schedule}, then the
    baselines), every method on the same seeds; pushes get a direction drawn per seed."""
    r = params.robustness
    base = with_noise(params, r.initial_joint_noise_rad)
    methods = [(m, None, s) for m, s in schedules.items()]
    methods += [(b, tuple(q_from_set(params, b)), None) for b in r.baselines]
    runs = []
    for kind, level in levels(params):
        extra = {"push_random_direction": True} if kind == "push_impulse_Ns" else {}
        disturbed = with_disturbance(base, **{KIND_FIELDS[kind]: level, **extra})
        for command in commands(params):
            labels = (("kind", kind), ("level", level), ("vx", command[0]), ("vy", command[1]))
            for j in range(r.seeds):
                for method, q, schedule in methods:
                    runs.append(Run(params=disturbed, method=method, seed_index=j, seed=seed_of(r.seed, j),
                                    duration_s=r.duration_s, labels=labels, command=command, q=q,
                                    schedule=schedule))
    return runs


def run_robustness(params: Params, schedules: dict[str, QSchedule], *, log=print) -> pl.DataFrame:
    """One row per rollout (kind, level, vx, vy, method, seed_index, fell, norms, composite);
    schedules: {method: schedule} (quad.methods.schedules.schedules_for)."""
    spec = executor_spec(params.collect, params.robustness.workers)
    outcomes = run_all(runs_for(params, schedules), spec, log=log, name="robustness")
    return table(outcomes)


def comparison(runs: pl.DataFrame, methods: list[str], baselines: list[str]) -> pl.DataFrame:
    """One row per (kind, level, command, schedule method, baseline) (paired_runs.compare_all)."""
    return compare_all(runs, GROUPS, methods, baselines)


def metrics(params: Params, runs: pl.DataFrame, methods: list[str]) -> dict:
    """DVC metrics per kind and level (over commands and seeds): fall rate (and Wilson CI) per
    method (schedules and baselines), and ``reduction_pct`` {method: {vs_baseline: {mean, lo, hi}}}
    of each schedule method against each baseline, with its two-stage CI over commands and seeds."""
    out: dict = {}
    every = (*methods, *params.robustness.baselines)
    for kind, level in levels(params):
        at = runs.filter((pl.col("kind") == kind) & (pl.col("level") == level))
        fell = {m: at.filter(pl.col("method") == m)["fell"].to_numpy() for m in every}
        entry: dict = {"fall_rate": {m: float(f.mean()) for m, f in fell.items()},
                       "fall_rate_ci": {m: list(wilson(int(f.sum()), f.size)) for m, f in fell.items()},
                       "reduction_pct": {}}
        for m in methods:
            for b in params.robustness.baselines:
                ci = stats.grid_ci(_reductions(at, m, b))
                entry["reduction_pct"].setdefault(m, {})[f"vs_{b}"] = {"mean": ci.mean, "lo": ci.lo, "hi": ci.hi}
        out.setdefault(kind, {})[f"{level:g}"] = entry
    return out


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score 95 % interval of a rate of k events in n trials."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (float(max(0.0, centre - half)), float(min(1.0, centre + half)))


def _reductions(at: pl.DataFrame, method: str, baseline: str):
    """Per-seed reductions (n_commands, n_seeds) of method against baseline."""
    rows = []
    for (vx, vy), _ in at.group_by(["vx", "vy"], maintain_order=True):
        cmd = at.filter((pl.col("vx") == vx) & (pl.col("vy") == vy))
        m = cmd.filter(pl.col("method") == method).sort("seed_index")["e_composite"].to_numpy()
        b = cmd.filter(pl.col("method") == baseline).sort("seed_index")["e_composite"].to_numpy()
        rows.append(stats.reduction_pct(b, m))
    return np.array(rows)


def report(params: Params, cmp: pl.DataFrame, m: dict, figure: str) -> str:
    """Per (kind, level) one row per method: its fall rate and, for a schedule method, its
    reduction against each baseline; then the per-command comparison."""
    r = params.robustness
    entries = [e for per_level in m.values() for e in per_level.values()]
    methods = list(entries[0]["reduction_pct"]) if entries else []
    lines = ["# Robustness of the tuned Q to disturbances", "",
             f"Q schedules {', '.join(methods)} (Q at the command; refined: the refine stage's; a tuner's: "
             f"log-Q bilinear between its tuned nodes, clamped at the edges) vs {', '.join(r.baselines)}; "
             f"{r.duration_s:g} s rollouts, "
             f"{r.seeds} paired seeds (initial joint noise {r.initial_joint_noise_rad:g} rad; pushes at "
             f"{params.sim.disturbance.push_time_s:g} s over {params.sim.disturbance.push_duration_s:g} s, direction "
             f"drawn per seed). One kind at a time, the others off. Fall rates with Wilson 95 % intervals. "
             f"Reduction: per-seed (baseline - method) / baseline, mean and 95 % paired bootstrap CI "
             f"(quad.compare.stats).", "",
             "## Per kind, level and method (over commands and seeds)", "",
             "| kind | level | method | fall rate [CI] | "
             + " | ".join(f"reduction vs {b} % [CI]" for b in r.baselines) + " |",
             "|" + "---|" * (4 + len(r.baselines))]
    for kind, per_level in m.items():
        for level, e in per_level.items():
            for name in e["fall_rate"]:
                lo, hi = e["fall_rate_ci"][name]
                cells = [kind, level, name, f"{e['fall_rate'][name]:.2f} [{lo:.2f}, {hi:.2f}]"]
                for b in r.baselines:
                    c = e["reduction_pct"].get(name, {}).get(f"vs_{b}")
                    cells.append("-" if c is None else f"{c['mean']:+.1f} [{c['lo']:+.1f}, {c['hi']:+.1f}]")
                lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"![composite and falls against the level]({figure})", "",
              "## Per command", "", markdown(cmp, GROUPS), ""]
    return "\n".join(lines)


def plot(params: Params, runs: pl.DataFrame, path: str | Path) -> None:
    """Per kind: mean composite (top) and fall rate (bottom) against the level, one line per method
    (solid: the schedules, dashed: the constant Q sets)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = list(KIND_FIELDS)
    fig, axes = plt.subplots(2, len(kinds), figsize=(4.0 * len(kinds), 5.6), dpi=110, squeeze=False)
    for col, kind in enumerate(kinds):
        at = runs.filter(pl.col("kind") == kind)
        for method in runs["method"].unique(maintain_order=True).to_list():
            g = (at.filter(pl.col("method") == method).group_by("level")
                 .agg(pl.col("e_composite").mean(), pl.col("fell").mean()).sort("level"))
            style = "s--" if method in params.robustness.baselines else "o-"
            axes[0, col].plot(g["level"], g["e_composite"], style, label=method)
            axes[1, col].plot(g["level"], g["fell"], style, label=method)
        axes[0, col].set_title(kind, fontsize=10)
        axes[1, col].set_xlabel(kind)
        axes[1, col].set_ylim(-0.05, 1.05)
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("mean composite")
    axes[1, 0].set_ylabel("fall rate")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)
