"""Stage `profiles`: the Q schedules under commands that change over time (held-out check).

Every built-in profile of profiles.names (quad.sim.profile) is walked by each Q schedule (Q re-read
at the command of every MPC step, so Q changes as the robot speeds up, turns and slows): the
optimise stage's (``optimised``, always) and those of profiles.schedules (``refined``, the refine
stage's; a tuner's, log-Q bilinear between its tuned nodes: quad.methods.schedules), and by each
constant Q set of profiles.baselines, on the same profiles.seeds seeds (paired: the initial joint
noise of profiles.initial_joint_noise_rad). The composite is the paper's, over the whole profile,
against the time-varying reference. Outputs: a row per rollout, a comparison per (profile,
schedule method, baseline) with bootstrap CIs over seeds, the report, DVC metrics and, per profile,
a figure of commanded against actual velocity over time, one line per method (seed 0).
"""

from __future__ import annotations

from pathlib import Path

import polars as pl

from quad.compare.paired_runs import Run, RunOutcome, compare_all, markdown, run_all, seed_of, table, with_noise
from quad.config import ConfigError, Params, q_from_set
from quad.parallel import executor_spec
from quad.sim.profile import ProfileError, resolve
from quad.store.q_table import QSchedule


def runs_for(params: Params, schedules: dict[str, QSchedule]) -> list[Run]:
    """Every (profile, method, seed) run (schedules: {method: schedule}, then the baselines), every
    method on the same seeds; seed 0's keep their velocity trace (the figure)."""
    cfg = params.profiles
    base = with_noise(params, cfg.initial_joint_noise_rad)
    for name in cfg.names:
        try:
            resolve(name, cfg.duration_s)
        except ProfileError as exc:
            raise ConfigError(f"profiles.names: {exc}") from None
    runs = []
    for name in cfg.names:
        for j in range(cfg.seeds):
            common = dict(params=base, seed_index=j, seed=seed_of(cfg.seed, j), duration_s=cfg.duration_s,
                          labels=(("profile", name),), profile=name, keep_trace=j == 0)
            runs.extend(Run(method=m, schedule=s, **common) for m, s in schedules.items())
            runs.extend(Run(method=b, q=tuple(q_from_set(params, b)), **common) for b in cfg.baselines)
    return runs


def run_profiles(params: Params, schedules: dict[str, QSchedule], *, log=print
                 ) -> tuple[pl.DataFrame, list[RunOutcome]]:
    """(one row per rollout, the outcomes with a velocity trace); schedules: {method: schedule}
    (quad.methods.schedules.schedules_for)."""
    spec = executor_spec(params.collect, params.profiles.workers)
    outcomes = run_all(runs_for(params, schedules), spec, log=log, name="profiles")
    return table(outcomes), [o for o in outcomes if o.trace is not None]


def comparison(runs: pl.DataFrame, methods: list[str], baselines: list[str]) -> pl.DataFrame:
    """One row per (profile, schedule method, baseline) (quad.compare.paired_runs.compare_all)."""
    return compare_all(runs, ["profile"], methods, baselines)


def metrics(cmp: pl.DataFrame) -> dict:
    """DVC metrics {profile: {method: {vs_baseline: composites, reduction and its CI, falls, seeds}}}."""
    out: dict = {}
    for r in cmp.iter_rows(named=True):
        out.setdefault(r["profile"], {}).setdefault(r["method"], {})[f"vs_{r['baseline']}"] = {
            k: r[k] for k in ("composite_method", "composite_baseline", "reduction_pct", "reduction_lo",
                              "reduction_hi", "falls_method", "falls_baseline", "seeds")}
    return out


def report(params: Params, cmp: pl.DataFrame, figures: dict[str, str]) -> str:
    cfg = params.profiles
    methods = ", ".join(cmp["method"].unique(maintain_order=True).to_list()) if cmp.height else "optimised"
    lines = ["# Validation under command profiles", "",
             f"The Q schedules {methods} (Q re-read at the command of every MPC step; refined: the refine "
             f"stage's; a tuner's: log-Q bilinear between its tuned nodes, clamped at the edges) against "
             f"constant Q sets, "
             f"{cfg.duration_s:g} s per profile, {cfg.seeds} paired seeds (initial joint noise "
             f"{cfg.initial_joint_noise_rad:g} rad). Composite: the paper's norm over the whole profile against "
             f"the time-varying reference (it grows with the run's length: compare within a row). Reduction: "
             f"per-seed (baseline - method) / baseline, mean and 95 % paired bootstrap CI over seeds "
             f"(quad.compare.stats).", "", markdown(cmp, ["profile"]), ""]
    for name, path in figures.items():
        lines += [f"![{name}: commanded vs actual velocity]({path})", ""]
    return "\n".join(lines)


def plot_velocity(outcomes: list[RunOutcome], profile: str, path: str | Path) -> None:
    """Commanded and actual COM velocity (x and y) over time, one line per method (seed 0): solid
    for the schedules, dashed for the constant Q sets."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(7.0, 4.8), dpi=110, sharex=True)
    drawn_cmd = False
    for o in outcomes:
        if o.run.profile != profile:
            continue
        t, tr = o.trace["time_s"], o.trace
        for k, ax in enumerate(axes):
            if not drawn_cmd:
                ax.plot(t, tr["v_cmd"][:, k], "k-", lw=2.0, alpha=0.35, label="commanded")
            label = o.run.method + (" (fell)" if o.fell else "")
            ax.plot(t, tr["v"][:, k], "-" if o.run.schedule is not None else "--", lw=1.0, label=label)
        drawn_cmd = True
    for ax, axis in zip(axes, ("x", "y"), strict=True):
        ax.set_ylabel(f"v_{axis} (m/s)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("time (s)")
    fig.suptitle(f"Profile {profile}: commanded vs actual COM velocity (seed 0)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)

