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

Load that changes while walking (profiles.payload_kg > 0): two more profiles, each the command
profile profiles.payload_profile, walked by every method on the same seeds: ``<profile>, payload
step`` (the payload put on at profiles.payload_at_s) and ``<profile>, payload removed`` (carried
from the start, taken off then), at sim.disturbance.payload_offset_B_m. The Q schedules read the
command only: these rows show what a fixed schedule does when the load changes under it (the
load-aware schedule is the adaptive_validate stage's).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import polars as pl

from quad.compare.paired_runs import Run, RunOutcome, compare_all, markdown, run_all, seed_of, table, with_noise
from quad.config import Params, q_from_set
from quad.parallel import executor_spec
from quad.sim.disturbance import with_disturbance
from quad.sim.profile_fields import check_profiles
from quad.store.q_table import QSchedule

STEP, REMOVED = "payload step", "payload removed"


@dataclasses.dataclass(frozen=True)
class ProfileCase:
    """One profile the stage walks: its label (the comparison's ``profile``), the command profile (a
    built-in or a file), the payload event ("", STEP or REMOVED) and the params it runs under."""

    label: str
    profile: str
    event: str
    params: Params

    @property
    def figure(self) -> str:
        """The file name of its velocity figure."""
        return Path(self.profile).stem + (f"_{self.event.replace(' ', '_')}" if self.event else "") + "_velocity.png"


def profile_cases(params: Params) -> list[ProfileCase]:
    """Every profile the stage walks: profiles.names as they are, then, with profiles.payload_kg > 0,
    profiles.payload_profile under the payload step and the payload removal (sim.disturbance's payload
    fields set; the initial joint noise not yet applied)."""
    cfg = params.profiles
    check_profiles(params, "profiles.")
    cases = [ProfileCase(name, name, "", params) for name in cfg.names]
    if cfg.payload_kg > 0:
        load = dict(payload_kg=cfg.payload_kg, payload_offset_B_m=params.sim.disturbance.payload_offset_B_m)
        for event, timing in ((STEP, dict(payload_at_s=cfg.payload_at_s, payload_off_s=0.0)),
                              (REMOVED, dict(payload_at_s=0.0, payload_off_s=cfg.payload_at_s))):
            cases.append(ProfileCase(f"{cfg.payload_profile}, {event}", cfg.payload_profile, event,
                                     with_disturbance(params, **load, **timing)))
    return cases


def runs_for(params: Params, schedules: dict[str, QSchedule]) -> list[Run]:
    """Every (profile, method, seed) run (schedules: {method: schedule}, then the baselines), every
    method on the same seeds; seed 0's keep their velocity trace (the figure)."""
    cfg = params.profiles
    runs = []
    for case in profile_cases(params):
        base = with_noise(case.params, cfg.initial_joint_noise_rad)
        for j in range(cfg.seeds):
            common = dict(params=base, seed_index=j, seed=seed_of(cfg.seed, j), duration_s=cfg.duration_s,
                          labels=(("profile", case.label),), profile=case.profile, keep_trace=j == 0)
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
             f"(quad.compare.stats).", ""]
    if cfg.payload_kg > 0:
        lines += [f"Load that changes while walking: the {cfg.payload_profile} profile with a {cfg.payload_kg:g} kg "
                  f"payload put on at {cfg.payload_at_s:g} s (`{STEP}`) or carried from the start and taken off "
                  f"then (`{REMOVED}`), at sim.disturbance.payload_offset_B_m. The schedules read the command "
                  "only (Q that follows the load: reports/adaptive_validate.md).", ""]
    lines += [markdown(cmp, ["profile"]), ""]
    for name, path in figures.items():
        lines += [f"![{name}: commanded vs actual velocity]({path})", ""]
    return "\n".join(lines)


def plot_velocity(outcomes: list[RunOutcome], profile: str, path: str | Path) -> None:
    """Commanded and actual COM velocity (x and y) over time, one line per method (seed 0) of the profile
    labelled ``profile``: solid for the schedules, dashed for the constant Q sets."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(7.0, 4.8), dpi=110, sharex=True)
    drawn_cmd = False
    for o in outcomes:
        if o.run.label("profile") != profile:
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

