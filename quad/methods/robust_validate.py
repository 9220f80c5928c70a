"""Stage `robust_validate`: every Q method under fixed disturbance conditions, on paired seeds.

Conditions (quad.methods.robust_conditions.conditions): ``nominal`` (nothing), each level of robust.validate.payload_kg,
friction_coefficient and push_impulse_Ns alone, and two combined ones: the combined payload on the
combined low friction, and the combined payload with the combined push. A payload sits at an offset
drawn per seed, uniformly in robust.disturbances.payload's box; a push starts at push_time_s over
robust.disturbances.push.duration_s, its direction drawn per seed (U[0, 360) deg). Seed j is the
same draw for every method (paired), so differences are taken per seed.

Methods: ``robust`` (the robust_tune stage's schedule), ``robust_refined`` (robust_refine's),
``robust_offset`` (robust_offset's: robust_tune's times one offset tuned in simulation), ``optimised``
and robust.validate.schedules
(the nominal study's: refined, a tuner's), and the constant baselines (manual, reference), each at
each command of robust.validate.commands_*. Then, at each of the baselines' tuned nodes, the
robust schedules against the robust tuners (stage robust_baselines) and the manual Q on
robust.validate.node_seeds paired draws from the distribution itself, on the tuners' robust loss
(:func:`node_summary`). Reported per condition (over commands and seeds): the
fall rate with its Wilson 95 % interval, and the composite reduction against each baseline with
its two-stage bootstrap CI (quad.compare.stats.grid_ci); a fall's composite is its held norms (as
everywhere in the study: a fall is as bad as its frozen error).
"""

from __future__ import annotations

import numpy as np
import polars as pl

from quad.columns import Q_COLUMNS
from quad.compare import stats
from quad.compare.paired_runs import Run, compare_all, reductions_by_command, run_all, seed_of, table, with_noise
from quad.config import Params, q_from_set
from quad.config.commands import check_stage_commands
from quad.methods.baselines import nodes_for
from quad.methods.robust_baselines import robust_loss, yardstick
from quad.methods.robust_conditions import condition_runs, conditions
from quad.methods.robustness import wilson
from quad.parallel import executor_spec
from quad.sampling import derive_seed
from quad.sim.disturbance_draw import draw_disturbance, payload_offset_in_box_B_m
from quad.store.q_table import QSchedule

ROBUST = "robust"
ROBUST_REFINED = "robust_refined"
ROBUST_OFFSET = "robust_offset"
ROBUST_SCHEDULES = (ROBUST, ROBUST_REFINED, ROBUST_OFFSET)
"""The robust study's own schedules (robust_tune's, robust_refine's, robust_offset's), compared with the
robust tuners."""
MANUAL = "manual"
NODES = "tuned nodes"
"""The condition label of the runs at the tuned nodes, each under its own draw from the distribution."""
GROUPS = ["condition", "vx", "vy"]
OFFSET_STREAM = 13
"""SeedSequence stream of a validation seed's payload offset."""
NODE_STREAM = 17
"""Key of the tuned nodes' draws, after robust.validate.seed."""


def payload_offset_B_m(params: Params, seed_index: int) -> tuple[float, float, float]:
    """Seed j's payload offset (trunk frame), uniform in robust.disturbances.payload's box."""
    key = [params.robust.validate.seed, seed_index, OFFSET_STREAM]
    return payload_offset_in_box_B_m(params.robust.disturbances.payload, key)


def commands(params: Params) -> list[tuple[float, float]]:
    check_stage_commands(params, "robust.validate.")
    v = params.robust.validate
    return [(float(x), float(y)) for x, y in zip(v.commands_vx_mps, v.commands_vy_mps, strict=True)]


def runs_for(params: Params, schedules: dict[str, QSchedule]) -> list[Run]:
    """Every (condition, command, seed, method) run; schedules: {method: schedule} (robust first)."""
    v = params.robust.validate
    methods = [(m, {"schedule": s}) for m, s in schedules.items()]
    methods += [(b, {"q": tuple(q_from_set(params, b))}) for b in v.baselines]
    return condition_runs(params, commands(params), v.seeds, lambda j: seed_of(v.seed, j),
                          lambda j: payload_offset_B_m(params, j), lambda command: methods)


def node_runs(params: Params, robust: dict[str, QSchedule], tuned: pl.DataFrame | None) -> list[Run]:
    """At each of the baselines' nodes: the Q of each robust schedule ({method: schedule}: robust,
    robust_refined), each robust tuner's Q there (its method ``robust_<tuner>``) and the manual Q, on
    robust.validate.node_seeds paired draws from robust.disturbances (seed j's draw:
    (derive_seed(robust.validate.seed, NODE_STREAM, node), j))."""
    v = params.robust.validate
    base = with_noise(params, v.initial_joint_noise_rad)
    runs = []
    for n, (vx, vy) in enumerate(nodes_for(params)):
        methods = [(m, tuple(s(np.array([vx, vy])).tolist())) for m, s in robust.items()]
        methods.append((MANUAL, tuple(q_from_set(params, MANUAL))))
        if tuned is not None:
            at = tuned.filter(((pl.col("node_vx") - vx).abs() < 1e-6) & ((pl.col("node_vy") - vy).abs() < 1e-6))
            methods += [(f"robust_{row['tuner']}", tuple(row[c] for c in Q_COLUMNS))
                        for row in at.iter_rows(named=True)]
        labels = (("condition", NODES), ("vx", vx), ("vy", vy))
        for j in range(v.node_seeds):
            draw = draw_disturbance(params.robust.disturbances, seed=derive_seed(v.seed, NODE_STREAM, n), rollout_id=j)
            disturbed = draw.applied(base)
            for method, q in methods:
                runs.append(Run(params=disturbed, method=method, seed_index=j, seed=seed_of(v.seed, j),
                                duration_s=params.robust.collect.duration_s, labels=labels, command=(vx, vy), q=q))
    return runs


def run_robust_validate(params: Params, schedules: dict[str, QSchedule], tuned: pl.DataFrame | None = None, *,
                        log=print) -> pl.DataFrame:
    """One row per rollout (condition, vx, vy, method, seed_index, fell, norms, composite): the fixed
    conditions, then the tuned nodes (condition NODES)."""
    spec = executor_spec(params.collect, params.robust.validate.workers)
    robust = {m: s for m, s in schedules.items() if m in ROBUST_SCHEDULES}
    runs = runs_for(params, schedules) + node_runs(params, robust, tuned)
    return table(run_all(runs, spec, log=log, name="robust_validate"))


def node_summary(params: Params, runs: pl.DataFrame, robust_q: pl.DataFrame) -> dict:
    """At the tuned nodes, on the robust loss of robust_baselines (a fall: fall_cost; else composite /
    ē_n): each method's mean loss and falls per node, and per robust tuner the paired difference
    (tuner - robust) per node with its CI; ``not_worse``: nodes whose CI is not wholly below 0."""
    at = runs.filter(pl.col("condition") == NODES)
    nodes = nodes_for(params)
    ref = yardstick(robust_q, nodes)
    cost = params.robust.tune.fall_cost
    loss: dict[str, dict[int, np.ndarray]] = {}
    for n, (vx, vy) in enumerate(nodes):
        here = at.filter(((pl.col("vx") - vx).abs() < 1e-6) & ((pl.col("vy") - vy).abs() < 1e-6))
        for (method,), part in here.group_by(["method"], maintain_order=True):
            part = part.sort("seed_index")
            loss.setdefault(method, {})[n] = np.array([robust_loss(c, f, ref[n], cost) for c, f in
                                                       zip(part["e_composite"], part["fell"], strict=True)])
    out: dict = {"methods": {}, "vs_tuners": {}}
    for method, per_node in loss.items():
        every = np.concatenate(list(per_node.values()))
        falls = int(at.filter(pl.col("method") == method)["fell"].sum())
        out["methods"][method] = {"nodes": len(per_node), "mean_loss": float(every.mean()), "falls": falls,
                                  "rollouts": int(every.size)}
    for mine_name in (m for m in ROBUST_SCHEDULES if m in loss):
        for method, per_node in loss.items():
            if method in ROBUST_SCHEDULES or not method.startswith("robust_"):
                continue
            mine = sorted(per_node)
            diff = np.stack([per_node[n] - loss[mine_name][n] for n in mine])
            ci = stats.node_ci(diff)
            grid = stats.grid_ci(diff)
            out["vs_tuners"].setdefault(mine_name, {})[method] = {
                "nodes": len(mine), "not_worse": int(np.sum(ci.hi >= 0)), "better": int(np.sum(ci.lo > 0)),
                "worse": int(np.sum(ci.hi < 0)), "mean_diff": grid.mean, "mean_diff_lo": grid.lo,
                "mean_diff_hi": grid.hi}
    return out


def summary(params: Params, runs: pl.DataFrame, methods: list[str]) -> dict:
    """Per condition: fall rate and Wilson CI per method; reduction_pct {method: {vs_b: {mean, lo, hi}}} of
    every method against every baseline (two-stage CI over commands and seeds)."""
    v = params.robust.validate
    out: dict = {}
    for name, _ in conditions(params):
        at = runs.filter(pl.col("condition") == name)
        if at.height == 0:
            continue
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
                    ci = stats.grid_ci(reductions_by_command(at, m, b))
                    entry["reduction_pct"].setdefault(m, {})[f"vs_{b}"] = {"mean": float(ci.mean), "lo": float(ci.lo),
                                                                         "hi": float(ci.hi)}
        out[name] = entry
    return out


def verdict(params: Params, runs: pl.DataFrame, methods: list[str]) -> dict:
    """Per method: falls at nominal and over every disturbed condition (with the Wilson interval of the
    rate), the composite reduction against the first baseline at nominal and over every disturbed
    condition (two-stage CI over condition-commands and seeds), the worst disturbed condition's
    reduction and the mean height error at nominal."""
    v = params.robust.validate
    base = v.baselines[0]
    disturbed = [name for name, _ in conditions(params) if name != "nominal"]
    fixed = runs.filter(pl.col("condition") != NODES)
    out: dict = {"baseline": base, "methods": {}}
    for m in (*methods, *v.baselines):
        mine = fixed.filter(pl.col("method") == m)
        entry: dict = {}

        def at(condition: str, method: str = m) -> np.ndarray:
            return reductions_by_command(fixed.filter(pl.col("condition") == condition), method, base)

        for key, names in (("nominal", ["nominal"]), ("disturbed", disturbed)):
            fell = mine.filter(pl.col("condition").is_in(names))["fell"].to_numpy()
            entry[f"falls_{key}"] = [int(fell.sum()), int(fell.size)]
            entry[f"fall_rate_ci_{key}"] = list(wilson(int(fell.sum()), fell.size))
            if m != base:
                ci = stats.grid_ci(np.concatenate([at(c) for c in names]))
                entry[f"reduction_{key}"] = [float(ci.mean), float(ci.lo), float(ci.hi)]
        if m != base:
            worst = min(disturbed, key=lambda c: float(at(c).mean()))
            entry["worst"] = [worst, float(at(worst).mean())]
        entry["e_pz_nominal"] = float(mine.filter(pl.col("condition") == "nominal")["e_pz"].mean())
        out["methods"][m] = entry
    return out


def verdict_table(out: dict) -> str:
    """The verdict as Markdown (heading ``## Verdict``: the README's table)."""
    base = out["baseline"]
    lines = ["## Verdict", "",
             f"| method | falls nominal | falls disturbed [95 % CI of the rate] | vs {base} nominal % [CI] | "
             f"vs {base} disturbed % [CI] | worst disturbed condition vs {base} % | height error e_pz nominal |",
             "|---|---|---|---|---|---|---|"]
    for m, e in out["methods"].items():
        cells = [f"`{m}`", f"{e['falls_nominal'][0]}/{e['falls_nominal'][1]}",
                 f"{e['falls_disturbed'][0]}/{e['falls_disturbed'][1]} [{100 * e['fall_rate_ci_disturbed'][0]:.1f}, "
                 f"{100 * e['fall_rate_ci_disturbed'][1]:.1f}] %"]
        for key in ("nominal", "disturbed"):
            r = e.get(f"reduction_{key}")
            cells.append("-" if r is None else f"{r[0]:+.1f} [{r[1]:+.1f}, {r[2]:+.1f}]")
        cells.append("-" if "worst" not in e else f"{e['worst'][1]:+.1f} ({e['worst'][0]})")
        cells.append(f"{e['e_pz_nominal']:.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def comparison(runs: pl.DataFrame, methods: list[str], baselines: list[str]) -> pl.DataFrame:
    """Per fixed condition and command: every method against every baseline (paired_runs.compare_all)."""
    return compare_all(runs.filter(pl.col("condition") != NODES), GROUPS, methods, baselines)


def node_report(params: Params, nodes: dict) -> str:
    """The tuned nodes' section: mean robust loss per method, and the robust schedule against each tuner."""
    v = params.robust.validate
    lines = ["## Against the robust tuners at the tuned nodes", "",
             f"At each of the {len(nodes_for(params))} tuned nodes, {v.node_seeds} paired draws from the distribution "
             f"({params.robust.collect.duration_s:g} s rollouts). Loss: a fall costs {params.robust.tune.fall_cost:g}, "
             "a walk its composite over the manual Q's predicted one (the tuners' objective). Difference: tuner - "
             "robust per seed (positive: the robust schedule better), per node with its 95 % CI; not worse: nodes "
             "whose CI is not wholly below 0.", "",
             "| method | nodes | mean loss | falls / rollouts |", "|---|---|---|---|"]
    for method, e in nodes["methods"].items():
        lines.append(f"| {method} | {e['nodes']} | {e['mean_loss']:.3f} | {e['falls']}/{e['rollouts']} |")
    lines += ["", "| schedule | against | nodes | not worse | better / worse (CI) | mean difference [CI] |",
              "|---|---|---|---|---|---|"]
    for mine, against in nodes["vs_tuners"].items():
        for method, e in against.items():
            lines.append(f"| {mine} | {method} | {e['nodes']} | {e['not_worse']} of {e['nodes']} | {e['better']} / "
                         f"{e['worse']} | {e['mean_diff']:+.3f} [{e['mean_diff_lo']:+.3f}, {e['mean_diff_hi']:+.3f}] |")
    return "\n".join(lines)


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
