"""Stage `adaptive_validate`: the online load estimate, and what adapting to it buys, on paired seeds.

Three parts (adaptive.validate; a payload's offset drawn per seed in robust.disturbances.payload's
box, the same for every method; initial joint noise makes the seeds differ):

1. **The estimate after a step in load** (:func:`step_runs`): at each payload level, the payload put on
   at step_at_s while walking the first command under the fixed robust schedule, step_seeds seeds.
   Per rollout: the settling time (from the step until the estimate stays within
   settle_tolerance_kg of the payload to the end) and the bias (the estimate's mean error over the
   last second).
2. **Four ways of adapting** (:func:`load_runs`): every payload level on from the start, at each
   command, ``seeds`` paired seeds, each of the methods of :func:`methods`. The four cases of the
   issue are, with F the fixed robust schedule of the lowest mean composite over these runs (robust
   or robust_refined, both run): neither = F; model = F with mpc.adapt_mass; Q = the adaptive
   schedule (Q at the command and the estimate); both = the adaptive schedule with mpc.adapt_mass.
   Beside them: ``adaptive_oracle`` (the schedule at the true payload: does training on the true
   payload while running on the estimate matter?), the manual and reference Q, and the manual Q with
   mpc.adapt_mass.
3. **Load that changes while walking** (:func:`profile_runs`): the ``profile`` command profile with
   the payload put on at profile_at_s (``payload step``) or carried from the start and taken off then
   (``payload removed``), profile_seeds paired seeds, for both, Q, model, neither and manual.

Composite: the study's (held error after a fall); reductions are per seed against ``neither``
((neither - method) / neither, two-stage CI over commands and seeds, quad.compare.stats.grid_ci);
falls with their Wilson 95 % interval.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import polars as pl

from quad.compare import stats
from quad.compare.paired_runs import Run, RunOutcome, reductions_by_command, run_all, seed_of, table, with_noise
from quad.config import Params, q_from_set
from quad.config.commands import check_stage_commands
from quad.methods.robustness import wilson
from quad.parallel import executor_spec
from quad.sim.disturbance import with_disturbance
from quad.sim.disturbance_draw import payload_offset_in_box_B_m
from quad.sim.profile_fields import check_profiles
from quad.store.load_q_table import LoadQSchedule
from quad.store.q_table import QSchedule

ADAPTIVE = "adaptive"
ORACLE = "adaptive_oracle"
MASS = "+mass"
"""A method name's suffix: mpc.adapt_mass on (the SRBD mass follows the estimate)."""
MANUAL, REFERENCE = "manual", "reference"
OFFSET_STREAM = 23
"""SeedSequence stream of a seed's payload offset, after adaptive.validate.seed."""
CASES = ("neither", "model", "Q", "both")
STEP, REMOVED = "payload step", "payload removed"


@dataclasses.dataclass(frozen=True)
class Method:
    """How one method sets Q (a constant q, a schedule over the command, or one over (command, load))
    and whether the MPC's mass follows the load; oracle: both follow the true payload."""

    name: str
    q: tuple[float, ...] | None = None
    schedule: QSchedule | None = None
    load_schedule: LoadQSchedule | None = None
    adapt_mass: bool = False
    oracle: bool = False

    def run(self, params: Params, **fields) -> Run:
        mpc = dataclasses.replace(params.mpc, adapt_mass=self.adapt_mass)
        return Run(params=dataclasses.replace(params, mpc=mpc), method=self.name, q=self.q, schedule=self.schedule,
                   load_schedule=self.load_schedule, oracle_load=self.oracle, **fields)


def methods(params: Params, fixed: dict[str, QSchedule], adaptive: LoadQSchedule) -> list[Method]:
    """Every method of the four-way comparison (module docstring); fixed: {robust, robust_refined}."""
    out = []
    for name, schedule in fixed.items():
        out += [Method(name, schedule=schedule), Method(name + MASS, schedule=schedule, adapt_mass=True)]
    out += [Method(ADAPTIVE, load_schedule=adaptive), Method(ADAPTIVE + MASS, load_schedule=adaptive, adapt_mass=True),
            Method(ORACLE, load_schedule=adaptive, oracle=True)]
    manual = tuple(q_from_set(params, MANUAL))
    out += [Method(MANUAL, q=manual), Method(MANUAL + MASS, q=manual, adapt_mass=True),
            Method(REFERENCE, q=tuple(q_from_set(params, REFERENCE)))]
    return out


def payload_offset_B_m(params: Params, seed_index: int) -> tuple[float, float, float]:
    """Seed j's payload offset (trunk frame), uniform in robust.disturbances.payload's box."""
    key = [params.adaptive.validate.seed, seed_index, OFFSET_STREAM]
    return payload_offset_in_box_B_m(params.robust.disturbances.payload, key)


def commands(params: Params) -> list[tuple[float, float]]:
    check_stage_commands(params, "adaptive.validate.")
    v = params.adaptive.validate
    return [(float(x), float(y)) for x, y in zip(v.commands_vx_mps, v.commands_vy_mps, strict=True)]


def _loaded(params: Params, seed_index: int, payload_kg: float, **timing) -> Params:
    offset = payload_offset_B_m(params, seed_index) if payload_kg > 0 else (0.0, 0.0, 0.0)
    return with_disturbance(params, payload_kg=payload_kg, payload_offset_B_m=offset, **timing)


def step_runs(params: Params, fixed: Method) -> list[Run]:
    """The step test: per payload level and seed, ``fixed`` walking the first command, the payload on at step_at_s."""
    v = params.adaptive.validate
    base = with_noise(params, v.initial_joint_noise_rad)
    return [fixed.run(_loaded(base, j, kg, payload_at_s=v.step_at_s if kg > 0 else 0.0), seed_index=j,
                      seed=seed_of(v.seed, j), duration_s=v.step_duration_s, command=commands(params)[0],
                      labels=(("part", "step"), ("payload_kg", kg)), keep_load=True)
            for kg in v.payload_kg for j in range(v.step_seeds)]


def load_runs(params: Params, every: list[Method]) -> list[Run]:
    """The four-way comparison's runs: payload level x command x seed x method."""
    v = params.adaptive.validate
    base = with_noise(params, v.initial_joint_noise_rad)
    runs = []
    for kg in v.payload_kg:
        for command in commands(params):
            labels = (("part", "load"), ("payload_kg", kg), ("vx", command[0]), ("vy", command[1]))
            for j in range(v.seeds):
                loaded = _loaded(base, j, kg)
                runs += [m.run(loaded, seed_index=j, seed=seed_of(v.seed, j), duration_s=v.duration_s,
                               command=command, labels=labels) for m in every]
    return runs


def profile_runs(params: Params, chosen: list[Method]) -> list[Run]:
    """The payload step and removal under the command profile, each of ``chosen`` on the same seeds."""
    v = params.adaptive.validate
    check_profiles(params, "adaptive.validate.")
    base = with_noise(params, v.initial_joint_noise_rad)
    timings = {STEP: {"payload_at_s": v.profile_at_s}, REMOVED: {"payload_off_s": v.profile_at_s}}
    runs = []
    for name, timing in timings.items():
        for j in range(v.profile_seeds):
            loaded = _loaded(base, j, v.profile_payload_kg, **timing)
            runs += [m.run(loaded, seed_index=j, seed=seed_of(v.seed, j), duration_s=v.profile_duration_s,
                           profile=v.profile, labels=(("part", name), ("payload_kg", v.profile_payload_kg),
                                                      ("vx", 0.0), ("vy", 0.0))) for m in chosen]
    return runs


def settling(outcome: RunOutcome, *, at_s: float, tolerance_kg: float) -> tuple[float, float]:
    """(settling time s after at_s, bias kg over the last second) of a step run's estimate (nan, nan: it fell)."""
    if outcome.fell:
        return float("nan"), float("nan")
    t, est, true = (outcome.trace[k] for k in ("tick_time_s", "load_estimate_kg", "payload_kg"))
    outside = np.flatnonzero((t >= at_s) & (np.abs(est - true) > tolerance_kg))
    settle = 0.0 if outside.size == 0 else float(t[min(outside[-1] + 1, t.size - 1)] - at_s)
    return settle, float(np.mean(est[t >= t[-1] - 1.0] - true[t >= t[-1] - 1.0]))


def step_table(params: Params, outcomes: list[RunOutcome]) -> pl.DataFrame:
    """One row per step run: payload_kg, seed_index, fell, settle_s, bias_kg."""
    v = params.adaptive.validate
    rows = []
    for o in outcomes:
        at = v.step_at_s if o.run.label("payload_kg") > 0 else 0.0
        settle, bias = settling(o, at_s=at, tolerance_kg=v.settle_tolerance_kg)
        rows.append({"payload_kg": float(o.run.label("payload_kg")), "seed_index": o.run.seed_index, "fell": o.fell,
                     "settle_s": settle, "bias_kg": bias})
    return pl.DataFrame(rows)


def run_adaptive_validate(params: Params, fixed: dict[str, QSchedule], adaptive: LoadQSchedule, *, log=print
                          ) -> tuple[pl.DataFrame, pl.DataFrame, dict]:
    """(step table, one row per four-way and profile rollout, the case -> method map)."""
    check_profiles(params, "adaptive.validate.")           # before the step and load runs, not after
    spec = executor_spec(params.collect, params.adaptive.validate.workers)
    every = methods(params, fixed, adaptive)
    by_name = {m.name: m for m in every}
    first = next(iter(fixed))
    step = step_table(params, run_all(step_runs(params, by_name[first]), spec, log=log, name="adaptive_validate step"))
    load = table(run_all(load_runs(params, every), spec, log=log, name="adaptive_validate load"))
    best = min(fixed, key=lambda m: float(load.filter(pl.col("method") == m)["e_composite"].mean()))
    cases = {"neither": best, "model": best + MASS, "Q": ADAPTIVE, "both": ADAPTIVE + MASS}
    chosen = [by_name[n] for n in (*cases.values(), MANUAL)]
    profiles = table(run_all(profile_runs(params, chosen), spec, log=log, name="adaptive_validate profiles"))
    return step, pl.concat([load, profiles], how="diagonal_relaxed"), cases


def versus(at: pl.DataFrame, method: str, baseline: str) -> list[float]:
    """[mean, lo, hi] of method's composite reduction % against baseline over the commands and seeds of at."""
    ci = stats.grid_ci(reductions_by_command(at, method, baseline))
    return [float(ci.mean), float(ci.lo), float(ci.hi)]


def summary(params: Params, step: pl.DataFrame, runs: pl.DataFrame, cases: dict) -> dict:
    """The stage's metrics: the step test per level; per payload level and part, each method's mean
    composite, falls (Wilson) and reduction against neither and manual."""
    v = params.adaptive.validate
    out: dict = {"cases": cases, "step": {}, "load": {}, "profiles": {}}
    for kg in v.payload_kg:
        at = step.filter(pl.col("payload_kg") == kg)
        walked = at.filter(~pl.col("fell"))
        entry = {"runs": at.height, "falls": int(at["fell"].sum())}
        for col in ("settle_s", "bias_kg"):
            values = walked[col].to_numpy()
            ci = stats.node_ci(values) if values.size > 1 else None
            entry[col] = [float(values.mean()), float(ci.lo[0]), float(ci.hi[0])] if ci else [float("nan")] * 3
            entry[f"{col}_max"] = float(np.abs(values).max()) if values.size else float("nan")
        out["step"][f"{kg:g} kg"] = entry
    parts = [("load", f"{kg:g} kg", runs.filter((pl.col("part") == "load") & (pl.col("payload_kg") == kg)))
             for kg in v.payload_kg]
    parts += [("profiles", name, runs.filter(pl.col("part") == name)) for name in (STEP, REMOVED)]
    for part, key, at in parts:
        entry = {}
        for m in at["method"].unique(maintain_order=True).to_list():
            mine = at.filter(pl.col("method") == m)
            fell = mine["fell"].to_numpy()
            entry[m] = {"composite": float(mine["e_composite"].mean()), "e_pz": float(mine["e_pz"].mean()),
                        "falls": [int(fell.sum()), int(fell.size)], "fall_rate_ci": list(wilson(int(fell.sum()),
                                                                                                fell.size))}
            for name, against in (("vs_neither", cases["neither"]), ("vs_manual", MANUAL)):
                if m != against:
                    entry[m][name] = versus(at, m, against)
        out[part][key] = entry
    return out


def ci_text(c: list[float]) -> str:
    """[mean, lo, hi] as '+m [+lo, +hi]'."""
    return f"{c[0]:+.1f} [{c[1]:+.1f}, {c[2]:+.1f}]"


def four_way_table(m: dict) -> str:
    """The four cases per payload level (heading ``## Four ways``: the README's table)."""
    cases = m["cases"]
    levels = list(m["load"])
    lines = ["## Four ways", "",
             f"neither = `{cases['neither']}` (the better fixed robust schedule here); model = it with the MPC's mass "
             "following the estimate; Q = the adaptive schedule at the estimate; both = Q and model. Composite "
             "reduction against neither, % [95 % CI] (positive: better), and falls.", "",
             "| payload | " + " | ".join(f"{c} (`{cases[c]}`)" for c in CASES[1:]) + " | falls " + "/".join(CASES) +
             " |", "|" + "---|" * (len(CASES) + 1)]
    for level in levels:
        e = m["load"][level]
        cells = [ci_text(e[cases[c]]["vs_neither"]) for c in CASES[1:]]
        falls = "/".join(str(e[cases[c]]["falls"][0]) for c in CASES)
        lines.append(f"| {level} | " + " | ".join(cells) + f" | {falls} of {e[cases['neither']]['falls'][1]} |")
    return "\n".join(lines)


def report(params: Params, m: dict) -> str:
    """The whole report: the estimate, the four ways, every method per level, the profiles."""
    v, est = params.adaptive.validate, params.control.load_estimator
    lines = ["# Adaptation to load", "",
             "## The estimate after a step in load", "",
             f"The payload put on at {v.step_at_s:g} s while walking ({commands(params)[0][0]:g}, "
             f"{commands(params)[0][1]:g}) m/s, {v.step_seeds} seeds per level. Estimator: the feet's vertical "
             f"contact force over (g + trunk a_z), mean over {est.window_cycles} gait cycle(s), then a {est.tau_s:g} s "
             "low-pass. "
             f"Settled: within {v.settle_tolerance_kg:g} kg of the payload from then to the end. Bias: mean error over "
             "the last second. Mean [95 % CI] over seeds, and the worst seed.", "",
             "| payload | settling time s | worst | bias kg | worst abs bias kg | falls |", "|---|---|---|---|---|---|"]
    for level, e in m["step"].items():
        s, b = e["settle_s"], e["bias_kg"]
        lines.append(f"| {level} | {s[0]:.2f} [{s[1]:.2f}, {s[2]:.2f}] | {e['settle_s_max']:.2f} | "
                     f"{b[0]:+.3f} [{b[1]:+.3f}, {b[2]:+.3f}] | {e['bias_kg_max']:.3f} | {e['falls']}/{e['runs']} |")
    lines += ["", four_way_table(m), "", "## Every method per payload", "",
              f"{len(commands(params))} commands x {v.seeds} paired seeds, {v.duration_s:g} s, payload on from the "
              "start at an offset drawn per seed. Composite (mean), reduction against neither and against manual "
              "(% [95 % CI]), falls [Wilson 95 % CI of the rate], height error e_pz.", ""]
    for part, title in (("load", None), ("profiles", "## Load that changes while walking")):
        if title:
            lines += ["", title, "",
                      f"Profile `{v.profile}` ({v.profile_duration_s:g} s), {v.profile_payload_kg:g} kg put on "
                      f"(step) or taken off (removed) at {v.profile_at_s:g} s, {v.profile_seeds} paired seeds.", ""]
        lines += ["| condition | method | composite | vs neither % | vs manual % | falls [CI] | e_pz |",
                  "|---|---|---|---|---|---|---|"]
        for key, entry in m[part].items():
            for method, e in entry.items():
                vs = [ci_text(e[k]) if k in e else "-" for k in ("vs_neither", "vs_manual")]
                lo, hi = e["fall_rate_ci"]
                lines.append(f"| {key} | {method} | {e['composite']:.3f} | {vs[0]} | {vs[1]} | "
                             f"{e['falls'][0]}/{e['falls'][1]} [{100 * lo:.1f}, {100 * hi:.1f}] % | {e['e_pz']:.3f} |")
    return "\n".join(lines) + "\n"
