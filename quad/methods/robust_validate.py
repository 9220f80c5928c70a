"""Stage `robust_validate`: every Q method under fixed disturbance conditions, on paired seeds.

Conditions (:func:`conditions`): ``nominal`` (nothing), each level of robust.validate.payload_kg,
friction_coefficient and push_impulse_Ns alone, and two combined ones: the combined payload on the
combined low friction, and the combined payload with the combined push. A payload sits at an offset
drawn per seed, uniformly in robust.disturbances.payload's box; a push starts at push_time_s over
robust.disturbances.push.duration_s, its direction drawn per seed (U[0, 360) deg). Seed j is the
same draw for every method (paired), so differences are taken per seed.

Methods: ``robust`` (the robust_tune stage's schedule), ``optimised`` and robust.validate.schedules
(the nominal study's: refined, a tuner's), and the constant baselines (manual, reference), each at
each command of robust.validate.commands_*. Reported per condition (over commands and seeds): the
fall rate with its Wilson 95 % interval, and the composite reduction against each baseline with
its two-stage bootstrap CI (quad.compare.stats.grid_ci); a fall's composite is its held norms (as
everywhere in the study: a fall is as bad as its frozen error).
"""

from __future__ import annotations

import numpy as np
import polars as pl

from quad.compare import stats
from quad.compare.paired_runs import Run, compare_all, run_all, seed_of, table, with_noise
from quad.config import Params, q_from_set
from quad.methods.robustness import wilson
from quad.parallel import executor_spec
from quad.sim.disturbance import with_disturbance
from quad.store.q_table import QSchedule

ROBUST = "robust"
GROUPS = ["condition", "vx", "vy"]
OFFSET_STREAM = 13
"""SeedSequence stream of a validation seed's payload offset."""


def conditions(params: Params) -> list[tuple[str, dict]]:
    """(name, sim.disturbance fields but the offset) of every condition, in report order."""
    v = params.robust.validate
    push = {"push_time_s": v.push_time_s, "push_duration_s": params.robust.disturbances.push.duration_s,
            "push_random_direction": True}
    out: list[tuple[str, dict]] = [("nominal", {})]
    out += [(f"payload {kg:g} kg", {"payload_kg": kg}) for kg in v.payload_kg]
    out += [(f"friction {mu:g}", {"friction_coefficient": mu}) for mu in v.friction_coefficient]
    out += [(f"push {ns:g} N s", {"push_impulse_Ns": ns, **push}) for ns in v.push_impulse_Ns]
    out.append((f"payload {v.combined_payload_kg:g} kg + friction {v.combined_friction_coefficient:g}",
                {"payload_kg": v.combined_payload_kg, "friction_coefficient": v.combined_friction_coefficient}))
    out.append((f"payload {v.combined_payload_kg:g} kg + push {v.combined_push_impulse_Ns:g} N s",
                {"payload_kg": v.combined_payload_kg, "push_impulse_Ns": v.combined_push_impulse_Ns, **push}))
    return out


def payload_offset_B_m(params: Params, seed_index: int) -> tuple[float, float, float]:
    """Seed j's payload offset (trunk frame), uniform in robust.disturbances.payload's box."""
    box = params.robust.disturbances.payload
    rng = np.random.default_rng(np.random.SeedSequence([params.robust.validate.seed, seed_index, OFFSET_STREAM]))
    return tuple(rng.uniform(box.offset_lo_B_m, box.offset_hi_B_m).tolist())


def commands(params: Params) -> list[tuple[float, float]]:
    v = params.robust.validate
    return [(float(x), float(y)) for x, y in zip(v.commands_vx_mps, v.commands_vy_mps, strict=True)]


def runs_for(params: Params, schedules: dict[str, QSchedule]) -> list[Run]:
    """Every (condition, command, seed, method) run; schedules: {method: schedule} (robust first)."""
    v = params.robust.validate
    base = with_noise(params, v.initial_joint_noise_rad)
    methods = [(m, None, s) for m, s in schedules.items()]
    methods += [(b, tuple(q_from_set(params, b)), None) for b in v.baselines]
    runs = []
    for name, fields in conditions(params):
        for command in commands(params):
            labels = (("condition", name), ("vx", command[0]), ("vy", command[1]))
            for j in range(v.seeds):
                offset = payload_offset_B_m(params, j) if fields.get("payload_kg", 0) > 0 else (0.0, 0.0, 0.0)
                disturbed = with_disturbance(base, **fields, payload_offset_B_m=offset)
                for method, q, schedule in methods:
                    runs.append(Run(params=disturbed, method=method, seed_index=j, seed=seed_of(v.seed, j),
                                    duration_s=v.duration_s, labels=labels, command=command, q=q, schedule=schedule))
    return runs


def run_robust_validate(params: Params, schedules: dict[str, QSchedule], *, log=print) -> pl.DataFrame:
    """One row per rollout (condition, vx, vy, method, seed_index, fell, norms, composite)."""
    spec = executor_spec(params.collect, params.robust.validate.workers)
    return table(run_all(runs_for(params, schedules), spec, log=log, name="robust_validate"))


def summary(params: Params, runs: pl.DataFrame, methods: list[str]) -> dict:
    """Per condition: fall rate and Wilson CI per method; reduction_pct {method: {vs_b: {mean, lo, hi}}} of
    every method against every baseline (two-stage CI over commands and seeds)."""
    v = params.robust.validate
    out: dict = {}
    for name, _ in conditions(params):
        at = runs.filter(pl.col("condition") == name)
        entry: dict = {"fall_rate": {}, "fall_rate_ci": {}, "falls": {}, "runs": {}, "reduction_pct": {},
                       "e_pz": {}}
        for m in (*methods, *v.baselines):
            fell = at.filter(pl.col("method") == m)["fell"].to_numpy()
            entry["fall_rate"][m] = float(fell.mean())
            entry["fall_rate_ci"][m] = list(wilson(int(fell.sum()), fell.size))
            entry["falls"][m], entry["runs"][m] = int(fell.sum()), int(fell.size)
            entry["e_pz"][m] = float(at.filter(pl.col("method") == m)["e_pz"].mean())
            for b in v.baselines:
                if m != b:
                    ci = stats.grid_ci(_reductions(at, m, b))
                    entry["reduction_pct"].setdefault(m, {})[f"vs_{b}"] = {"mean": float(ci.mean), "lo": float(ci.lo),
                                                                         "hi": float(ci.hi)}
        out[name] = entry
    return out


def _reductions(at: pl.DataFrame, method: str, baseline: str) -> np.ndarray:
    """Per-seed reductions (n_commands, n_seeds) of method against baseline."""
    rows = []
    for _, cmd in at.group_by(["vx", "vy"], maintain_order=True):
        m = cmd.filter(pl.col("method") == method).sort("seed_index")["e_composite"].to_numpy()
        b = cmd.filter(pl.col("method") == baseline).sort("seed_index")["e_composite"].to_numpy()
        rows.append(stats.reduction_pct(b, m))
    return np.array(rows)


def comparison(runs: pl.DataFrame, methods: list[str], baselines: list[str]) -> pl.DataFrame:
    return compare_all(runs, GROUPS, methods, baselines)


def report(params: Params, m: dict, methods: list[str]) -> str:
    """The fall table (method x condition), then per condition the reductions against each baseline."""
    v = params.robust.validate
    every = [*methods, *v.baselines]
    names = list(m)
    n = next(iter(m.values()))["runs"][every[0]] if m else 0
    lines = ["# The robust schedule under disturbances", "",
             f"Every method at {len(commands(params))} commands x {v.seeds} paired seeds ({n} rollouts of "
             f"{v.duration_s:g} s per method and condition; initial joint noise {v.initial_joint_noise_rad:g} rad, a "
             "payload's offset and a push's direction drawn per seed, the same for every method; pushes at "
             f"{v.push_time_s:g} s). Falls: count / rollouts and the Wilson 95 % interval of the rate. Reduction: "
             "per-seed (baseline - method) / baseline composite, mean and 95 % CI over commands and seeds "
             "(quad.compare.stats.grid_ci; a fall's composite is its held error).", "",
             "## Falls", "",
             "| condition | " + " | ".join(every) + " |", "|" + "---|" * (1 + len(every))]
    for name in names:
        e = m[name]
        cells = [f"{e['falls'][k]}/{e['runs'][k]} [{e['fall_rate_ci'][k][0]:.2f}, {e['fall_rate_ci'][k][1]:.2f}]"
                 for k in every]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for b in v.baselines:
        others = [k for k in every if k != b]
        lines += ["", f"## Composite reduction against {b} (%, 95 % CI)", "",
                  "| condition | " + " | ".join(others) + " |", "|" + "---|" * (1 + len(others))]
        for name in names:
            cells = []
            for k in others:
                c = m[name]["reduction_pct"][k][f"vs_{b}"]
                cells.append(f"{c['mean']:+.1f} [{c['lo']:+.1f}, {c['hi']:+.1f}]")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "## Height error (mean e_pz)", "",
              "| condition | " + " | ".join(every) + " |", "|" + "---|" * (1 + len(every))]
    for name in names:
        lines.append(f"| {name} | " + " | ".join(f"{m[name]['e_pz'][k]:.3f}" for k in every) + " |")
    return "\n".join(lines)
