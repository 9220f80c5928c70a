"""Stage `robustness`: the tuned Q against the baselines under disturbances the MPC does not model.

For each disturbance kind (payload, friction, push: quad.sim.disturbance), varied alone over its
levels in the robustness section (the other kinds off), at every command of robustness.commands_*
(the paper's two first): the optimised schedule's Q at the command ("tuned") and each baseline Q
set, on the same robustness.seeds seeds (paired: the same initial joint noise and, for pushes,
the same direction ~ U[0, 360) deg; the push at sim.disturbance.push_time_s). Outputs: a row per
rollout, a comparison per (kind, level, command, baseline) with bootstrap CIs over seeds, a
Markdown report, DVC metrics (fall rates and reductions per kind and level) and a plot of the
composite and the fall rate against the level.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from quad.config import Params, q_from_set
from quad.pipeline import stats
from quad.pipeline.optimise import QSchedule
from quad.pipeline.paired_runs import (
    OPTIMISED,
    Run,
    compare,
    markdown,
    run_all,
    seed_of,
    table,
    with_disturbance,
    with_noise,
)

KIND_FIELDS = {"payload_kg": "payload_kg", "friction_coefficient": "friction_coefficient",
               "push_impulse_Ns": "push_impulse_Ns"}
"""Disturbance kind (a robustness field of levels) -> the sim.disturbance field it sets."""

GROUPS = ["kind", "level", "vx", "vy"]


def levels(params: Params) -> list[tuple[str, float]]:
    """Every (kind, level) of the robustness section, in order."""
    r = params.robustness
    return [(kind, float(v)) for kind in KIND_FIELDS for v in getattr(r, kind)]


def commands(params: Params) -> list[tuple[float, float]]:
    r = params.robustness
    return [(float(x), float(y)) for x, y in zip(r.commands_vx_mps, r.commands_vy_mps, strict=True)]


def runs_for(params: Params, schedule: QSchedule) -> list[Run]:
    """Every (kind, level, command, method, seed) run; pushes get a direction drawn per seed."""
    r = params.robustness
    base = with_noise(params, r.initial_joint_noise_rad)
    methods = [(OPTIMISED, None)] + [(b, tuple(q_from_set(params, b))) for b in r.baselines]
    runs = []
    for kind, level in levels(params):
        extra = {"push_random_direction": True} if kind == "push_impulse_Ns" else {}
        disturbed = with_disturbance(base, **{KIND_FIELDS[kind]: level, **extra})
        for command in commands(params):
            labels = (("kind", kind), ("level", level), ("vx", command[0]), ("vy", command[1]))
            for j in range(r.seeds):
                for method, q in methods:
                    runs.append(Run(params=disturbed, method=method, seed_index=j, seed=seed_of(r.seed, j),
                                    duration_s=r.duration_s, labels=labels, command=command, q=q,
                                    schedule=schedule if q is None else None))
    return runs


def run_robustness(params: Params, optimised: pl.DataFrame, *, log=print) -> pl.DataFrame:
    """One row per rollout (kind, level, vx, vy, method, seed_index, fell, norms, composite)."""
    outcomes = run_all(runs_for(params, QSchedule(optimised)), params.robustness.workers, log=log,
                       name="robustness")
    return table(outcomes)


def comparison(params: Params, runs: pl.DataFrame) -> pl.DataFrame:
    return pl.concat([compare(runs, GROUPS, b) for b in params.robustness.baselines])


def metrics(params: Params, runs: pl.DataFrame) -> dict:
    """DVC metrics per kind and level (over commands and seeds): fall rate per method, and per
    baseline the mean reduction with its two-stage CI over commands and seeds."""
    out: dict = {}
    for kind, level in levels(params):
        at = runs.filter((pl.col("kind") == kind) & (pl.col("level") == level))
        methods = (OPTIMISED, *params.robustness.baselines)
        fell = {m: at.filter(pl.col("method") == m)["fell"].to_numpy() for m in methods}
        entry: dict = {"fall_rate": {m: float(f.mean()) for m, f in fell.items()},
                       "fall_rate_ci": {m: list(wilson(int(f.sum()), f.size)) for m, f in fell.items()}}
        for b in params.robustness.baselines:
            red = _reductions(at, b)
            ci = stats.grid_ci(red)
            entry[f"reduction_vs_{b}_pct"] = {"mean": ci.mean, "lo": ci.lo, "hi": ci.hi}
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


def _reductions(at: pl.DataFrame, baseline: str):
    """Per-seed reductions (n_commands, n_seeds) of optimised against baseline."""
    rows = []
    for (vx, vy), _ in at.group_by(["vx", "vy"], maintain_order=True):
        cmd = at.filter((pl.col("vx") == vx) & (pl.col("vy") == vy))
        m = cmd.filter(pl.col("method") == OPTIMISED).sort("seed_index")["e_composite"].to_numpy()
        b = cmd.filter(pl.col("method") == baseline).sort("seed_index")["e_composite"].to_numpy()
        rows.append(stats.reduction_pct(b, m))
    return np.array(rows)


def report(params: Params, cmp: pl.DataFrame, m: dict, figure: str) -> str:
    r = params.robustness
    lines = ["# Robustness of the tuned Q to disturbances", "",
             f"Tuned (optimised schedule at the command) vs {', '.join(r.baselines)}; {r.duration_s:g} s rollouts, "
             f"{r.seeds} paired seeds (initial joint noise {r.initial_joint_noise_rad:g} rad; pushes at "
             f"{params.sim.disturbance.push_time_s:g} s over {params.sim.disturbance.push_duration_s:g} s, direction "
             f"drawn per seed). One kind at a time, the others off. Fall rates with Wilson 95 % intervals. "
             f"Reduction: per-seed (baseline - tuned) / baseline, mean and 95 % paired bootstrap CI "
             f"(quad.pipeline.stats).", "",
             "## Per kind and level (over commands and seeds)", "",
             "| kind | level | fall rate " + " | fall rate ".join((OPTIMISED, *r.baselines)) + " | "
             + " | ".join(f"reduction vs {b} % [CI]" for b in r.baselines) + " |",
             "|" + "---|" * (2 + 1 + 2 * len(r.baselines))]
    for kind, per_level in m.items():
        for level, e in per_level.items():
            cells = [kind, level] + [f"{e['fall_rate'][k]:.2f} [{e['fall_rate_ci'][k][0]:.2f}, "
                                     f"{e['fall_rate_ci'][k][1]:.2f}]" for k in (OPTIMISED, *r.baselines)]
            for b in r.baselines:
                c = e[f"reduction_vs_{b}_pct"]
                cells.append(f"{c['mean']:+.1f} [{c['lo']:+.1f}, {c['hi']:+.1f}]")
            lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"![composite and falls against the level]({figure})", "",
              "## Per command", "", markdown(cmp, GROUPS), ""]
    return "\n".join(lines)


def plot(params: Params, runs: pl.DataFrame, path: str | Path) -> None:
    """Per kind: mean composite (top) and fall rate (bottom) against the level, one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = list(KIND_FIELDS)
    fig, axes = plt.subplots(2, len(kinds), figsize=(4.0 * len(kinds), 5.6), dpi=110, squeeze=False)
    for col, kind in enumerate(kinds):
        at = runs.filter(pl.col("kind") == kind)
        for method in (OPTIMISED, *params.robustness.baselines):
            g = (at.filter(pl.col("method") == method).group_by("level")
                 .agg(pl.col("e_composite").mean(), pl.col("fell").mean()).sort("level"))
            style = "o-" if method == OPTIMISED else "s--"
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
