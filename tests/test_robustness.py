"""Stages `robustness` and `profiles` on a tiny configuration: paired seeds, tables, reports, metrics."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import polars as pl
import pytest
import yaml

from quad.columns import Q_COLUMNS
from quad.compare.paired_runs import OPTIMISED, Run, RunOutcome, compare, compare_all, table
from quad.config import ConfigError, params_from_dict, q_from_set
from quad.methods.robustness import runs_for
from quad.methods.schedules import REFINED, schedules_for, tuner_schedule
from tests.tiny_config import REPO, tiny_raw

METHODS = {OPTIMISED, REFINED, "cmaes", "manual"}     # the schedules of [refined, cmaes] and the baseline


def _raw(tmp_path):
    raw = tiny_raw()
    raw["robustness"].update(baselines=["manual"], commands_vx_mps=[0.7], commands_vy_mps=[0.0], payload_kg=[0.0, 5.0],
                             friction_coefficient=[0.3], push_impulse_Ns=[30.0], duration_s=0.5, seeds=2, workers=1)
    raw["sim"]["disturbance"].update(push_time_s=0.2)
    profile = tmp_path / "short.csv"
    profile.write_text("t_s,vx_mps,vy_mps\n0,0,0\n0.2,0.7,0\n0.5,0,0.2\n")
    raw["profiles"].update(names=[str(profile)], baselines=["manual"], duration_s=0.7, seeds=2, workers=1,
                           payload_kg=0.0, payload_profile=str(profile), payload_at_s=0.3)
    return raw


def _optimised(params) -> pl.DataFrame:
    q = np.array(q_from_set(params, "reference"))
    return pl.DataFrame([{"node_vx": vx, "node_vy": vy, **dict(zip(Q_COLUMNS, (q * (1 + vx)).tolist(), strict=True))}
                         for vx in (0.0, 0.7) for vy in (0.0, 0.2)])


def _tuned(params) -> pl.DataFrame:
    """The baselines' table: cmaes at both tuned nodes (0, 0) and (0.6, 0), bo at the first only."""
    q = np.array(q_from_set(params, "manual"))
    rows = [{"node_vx": vx, "node_vy": 0.0, "tuner": "cmaes", **dict(zip(Q_COLUMNS, (q * (1 + vx)).tolist(),
                                                                             strict=True))} for vx in (0.0, 0.6)]
    rows.append({**rows[0], "tuner": "bo"})
    return pl.DataFrame(rows).with_columns(best_composite_seen=pl.lit(1.0), rollouts_used=pl.lit(4))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("adapt")
    raw = _raw(tmp)
    (tmp / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    params = params_from_dict(raw)
    _optimised(params).write_parquet(tmp / "optimised_q.parquet")
    _optimised(params).with_columns(pl.col(c) * 1.5 for c in Q_COLUMNS).write_parquet(tmp / "refined_q.parquet")
    _tuned(params).write_parquet(tmp / "tuned_q.parquet")
    return tmp, params


def test_runs_are_paired_and_disturbed_one_kind_at_a_time(tiny):
    _, params = tiny
    opt = _optimised(params)
    schedules = schedules_for(params, "robustness.schedules", params.robustness.schedules, opt,
                              opt.with_columns(pl.col(c) * 1.5 for c in Q_COLUMNS), _tuned(params))
    assert list(schedules) == [OPTIMISED, REFINED, "cmaes"]
    runs = runs_for(params, schedules)
    assert len(runs) == 4 * 1 * 2 * 4                       # levels x commands x seeds x methods
    for r in runs:
        d = r.params.sim.disturbance
        on = [d.payload_kg > 0, d.friction_coefficient > 0, d.push_impulse_Ns > 0]
        kind, level = dict(r.labels)["kind"], dict(r.labels)["level"]
        assert sum(on) == (0 if level == 0 else 1)
        assert getattr(d, {"payload_kg": "payload_kg", "friction_coefficient": "friction_coefficient",
                           "push_impulse_Ns": "push_impulse_Ns"}[kind]) == level
        assert d.push_random_direction == (kind == "push_impulse_Ns")
        assert r.params.sim.initial_joint_noise_rad == params.robustness.initial_joint_noise_rad
    by_key = {}
    for r in runs:
        by_key.setdefault((r.labels, r.seed_index), set()).add((r.method, r.seed))
    for methods in by_key.values():                     # every method on the same simulator seed
        assert {m for m, _ in methods} == METHODS and len({s for _, s in methods}) == 1


def test_a_first_fall_late_in_the_runs_is_a_float_fall_time():
    """polars infers types from the first 100 rows: a fall at row 150 must not fail the table."""
    outcomes = [RunOutcome(Run(params=None, method="m", seed_index=i, seed=i, duration_s=3.0, labels=(("kind", "x"),)),
                           fell=i == 150, fall_time_s=2.94 if i == 150 else None, norms=np.ones(12), composite=1.0,
                           wall_s=0.1, trace=None) for i in range(160)]
    frame = table(outcomes)
    assert frame.schema["fall_time_s"] == pl.Float64
    assert frame["fall_time_s"].to_list() == [None] * 150 + [2.94] + [None] * 9
    assert table(outcomes[:3]).schema["fall_time_s"] == pl.Float64          # no fall: still a float column


def test_compare_refuses_unpaired_seeds():
    frame = pl.DataFrame({"g": ["a"] * 3, "method": [OPTIMISED, OPTIMISED, "manual"], "seed_index": [0, 1, 0],
                          "fell": [False] * 3, "e_composite": [1.0, 2.0, 3.0]})
    with pytest.raises(ValueError, match="not paired"):
        compare(frame, ["g"], "manual")


def test_a_tuner_schedule_is_bilinear_in_log_q_and_clamped_at_the_edges(tiny):
    _, params = tiny
    q = np.array(q_from_set(params, "manual"))
    factors = {(0.0, -0.6): 1.0, (0.0, 0.6): 4.0, (0.6, -0.6): 9.0, (0.6, 0.6): 36.0}   # a 2 x 2 table
    raw = _raw_for_nodes([0.0, 0.6], [-0.6, 0.6])
    table = pl.DataFrame([{"node_vx": vx, "node_vy": vy, "tuner": "cmaes", **dict(zip(Q_COLUMNS, (q * f).tolist(),
                                                                                        strict=True))}
                          for (vx, vy), f in factors.items()])
    s = tuner_schedule(params_from_dict(raw), table, "cmaes", "profiles.schedules")
    for (vx, vy), f in factors.items():
        np.testing.assert_allclose(s(np.array([vx, vy])), q * f, rtol=1e-12)
    np.testing.assert_allclose(s(np.array([0.3, 0.0])), q * 6.0, rtol=1e-12)    # (1*4*9*36)^(1/4); linear: 12.5
    np.testing.assert_allclose(s(np.array([0.3, -0.6])), q * 3.0, rtol=1e-12)   # midway on an edge: sqrt(1*9)
    np.testing.assert_allclose(s(np.array([0.15, -0.6])), q * 3.0 ** 0.5, rtol=1e-12)   # 1/4 of the way: 9^(1/4)
    np.testing.assert_allclose(s(np.array([-2.0, 3.0])), q * 4.0, rtol=1e-12)   # outside: the nearest corner


def _raw_for_nodes(vx, vy, **baselines):
    raw = tiny_raw()
    raw["baselines"].update(nodes_vx_mps=vx, nodes_vy_mps=vy, **baselines)
    return raw


def test_a_tuner_that_did_not_tune_every_node_is_refused_naming_the_field(tiny):
    _, params = tiny
    with pytest.raises(ConfigError) as exc:
        tuner_schedule(params, _tuned(params), "bo", "robustness.schedules")
    line = str(exc.value)
    assert "\n" not in line and line.startswith("robustness.schedules: tuner 'bo' has Q at 1 of the 2 tuned nodes")
    with pytest.raises(ConfigError, match=r"^profiles.schedules: tuner 'random' has Q at 0 of the 2"):
        tuner_schedule(params, _tuned(params), "random", "profiles.schedules")
    raw = tiny_raw()                                    # bo_nodes = 1 of the 2 tuned nodes: refused at load
    raw["robustness"]["schedules"] = ["bo"]
    with pytest.raises(ConfigError, match=r"^robustness.schedules: 'bo' tunes only the first 1 of the 2 tuned "):
        params_from_dict(raw)
    raw["baselines"]["bo_nodes"] = 0                    # 0: BO at every node, a full grid
    assert params_from_dict(raw).robustness.schedules == ("bo",)


@pytest.mark.parametrize(("field", "value", "problem"), [
    ("profiles", ["nelder_mead"], "profiles.schedules: 'nelder_mead' is neither refined nor a tuner"),
    ("robustness", [OPTIMISED], "robustness.schedules: 'optimised' is neither refined nor a tuner"),
    ("profiles", ["refined", "refined"], "profiles.schedules: ['refined', 'refined'] names a schedule twice"),
    ("robustness", "refined", "robustness.schedules: expected a non-empty list"),
])
def test_bad_schedules_are_one_line_naming_the_field(field, value, problem):
    raw = tiny_raw()
    raw[field]["schedules"] = value
    with pytest.raises(ConfigError) as exc:
        params_from_dict(raw)
    assert str(exc.value).startswith(problem) and "\n" not in str(exc.value)


def test_a_schedule_named_like_a_baseline_is_refused():
    raw = tiny_raw()
    raw["mpc"]["q_sets"]["cmaes"] = dict(raw["mpc"]["q_sets"]["manual"])
    raw["robustness"]["baselines"] = ["manual", "cmaes"]
    with pytest.raises(ConfigError, match=r"^robustness.schedules: 'cmaes' is also a baseline Q set"):
        params_from_dict(raw)


def test_a_tuner_not_in_baselines_tuners_is_refused():
    raw = _raw_for_nodes([0.0, 0.6], [0.0], tuners=["random"])
    raw["profiles"]["schedules"] = ["cmaes"]
    with pytest.raises(ConfigError, match=r"^profiles.schedules: 'cmaes' is neither refined nor a tuner of "
                                          r"baselines.tuners \(\['random'\]\)"):
        params_from_dict(raw)
    raw["profiles"]["schedules"] = []     # the optimised schedule alone: `-` for the stage's inputs, not []
    with pytest.raises(ConfigError, match=r"^profiles.schedules: expected a non-empty list"):
        params_from_dict(raw)


def test_compare_all_has_fixed_columns_and_one_row_per_group_method_baseline():
    frame = pl.DataFrame({"g": ["a"] * 6, "method": [OPTIMISED, OPTIMISED, "x", "x", "manual", "manual"],
                          "seed_index": [0, 1] * 3, "fell": [False] * 5 + [True],
                          "e_composite": [1.0, 2.0, 3.0, 2.0, 2.0, 4.0]})
    cmp = compare_all(frame, ["g"], [OPTIMISED, "x"], ["manual"])
    assert cmp["method"].to_list() == [OPTIMISED, "x"] and cmp["baseline"].to_list() == ["manual"] * 2
    assert cmp["composite_method"].to_list() == [1.5, 2.5] and cmp["falls_baseline"].to_list() == [1, 1]
    assert cmp["reduction_pct"].to_list() == pytest.approx([50.0, 0.0])   # mean per seed: (50, 50), (-50, 50)
    assert compare(frame, ["g"], "manual", "x").columns == cmp.columns        # concatenable across methods


def _stage(name, tmp, *outs, params="params.yaml", inputs=("refined_q.parquet", "tuned_q.parquet")):
    cmd = [sys.executable, str(REPO / "stages" / f"{name}.py"), str(tmp / params),
           str(tmp / "optimised_q.parquet"), *[str(tmp / o) for o in outs],
           *[i if i == "-" else str(tmp / i) for i in inputs]]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=env, timeout=300)


def test_robustness_stage_writes_table_report_metrics_and_plot(tiny):
    tmp, _ = tiny
    done = _stage("robustness", tmp, "rob", "rob.md", "rob.json", "figs/rob.png")
    assert done.returncode == 0, done.stderr
    runs = pl.read_parquet(tmp / "rob" / "runs.parquet")
    assert runs.height == 32 and set(runs["kind"]) == {"payload_kg", "friction_coefficient", "push_impulse_Ns"}
    assert runs["e_composite"].is_finite().all()
    for _, at in runs.group_by(["kind", "level", "seed_index"]):          # every method on every seed
        assert sorted(at["method"]) == sorted(METHODS)
    cmp = pl.read_parquet(tmp / "rob" / "comparison.parquet")
    assert cmp.height == 4 * 3 and set(cmp["method"]) == METHODS - {"manual"} and set(cmp["seeds"]) == {2}
    m = json.loads((tmp / "rob.json").read_text())
    entry = m["payload_kg"]["5"]
    assert set(entry["fall_rate"]) == METHODS
    assert set(entry["reduction_pct"]) == METHODS - {"manual"}
    for method in METHODS - {"manual"}:
        ci = entry["reduction_pct"][method]["vs_manual"]
        assert ci["lo"] <= ci["mean"] <= ci["hi"]
    report = (tmp / "rob.md").read_text()
    assert "| payload_kg | 5 | refined |" in report and "| payload_kg | 5 | manual |" in report
    assert "figs/rob.png" in report
    assert (tmp / "figs" / "rob.png").stat().st_size > 0
    # A push moves the robot: the pushed runs differ from the undisturbed ones at the same seed.
    base = runs.filter((pl.col("kind") == "payload_kg") & (pl.col("level") == 0.0)).sort("method", "seed_index")
    push = runs.filter(pl.col("kind") == "push_impulse_Ns").sort("method", "seed_index")
    assert np.all(push["e_composite"].to_numpy() > base["e_composite"].to_numpy())


def test_profiles_stage_runs_every_schedule_on_the_same_seeds(tiny):
    tmp, _ = tiny
    done = _stage("profiles", tmp, "prof", "prof.md", "prof.json", "pfigs")
    assert done.returncode == 0, done.stderr
    runs = pl.read_parquet(tmp / "prof" / "runs.parquet")
    assert runs.height == 8 and set(runs["method"]) == METHODS
    for _, at in runs.group_by("seed_index"):
        assert sorted(at["method"]) == sorted(METHODS)
    m = json.loads((tmp / "prof.json").read_text())
    (name,) = m
    assert set(m[name]) == METHODS - {"manual"}
    assert {m[name][k]["vs_manual"]["seeds"] for k in m[name]} == {2}
    report = (tmp / "prof.md").read_text()
    assert all(f"| {name} | {k} | manual |" in report for k in m[name])
    assert list((tmp / "pfigs").glob("*_velocity.png"))


def test_profiles_stage_with_no_refined_or_tuned_table_runs_as_before(tiny):
    tmp, _ = tiny
    done = _stage("profiles", tmp, "prof0", "prof0.md", "prof0.json", "pfigs0", inputs=("-", "-"))
    assert done.returncode == 0, done.stderr
    runs = pl.read_parquet(tmp / "prof0" / "runs.parquet")
    assert runs.height == 4 and sorted(runs["method"].unique()) == ["manual", OPTIMISED]
    m = json.loads((tmp / "prof0.json").read_text())
    (name,) = m
    assert list(m[name]) == [OPTIMISED] and m[name][OPTIMISED]["vs_manual"]["seeds"] == 2
    bad = dict(_raw(tmp))
    bad["profiles"] = {**bad["profiles"], "names": ["zigzag"]}
    (tmp / "bad.yaml").write_text(yaml.safe_dump(bad, sort_keys=False))
    done = _stage("profiles", tmp, "p2", "p2.md", "p2.json", "f2", params="bad.yaml", inputs=("-", "-"))
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "profiles.names" in done.stderr
    assert not (tmp / "p2.md").exists()


def test_profiles_stage_puts_a_payload_on_and_takes_it_off_while_walking(tiny):
    """profiles.payload_kg > 0: the payload profile twice more, the payload put on at payload_at_s and taken
    off then, every method on the same seeds; the profiles without a payload are the rows of before."""
    tmp, _ = tiny
    raw = _raw(tmp)
    raw["profiles"]["payload_kg"] = 7.5
    (tmp / "load.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    done = _stage("profiles", tmp, "pl", "pl.md", "pl.json", "plfigs", params="load.yaml", inputs=("-", "-"))
    assert done.returncode == 0, done.stderr
    runs = pl.read_parquet(tmp / "pl" / "runs.parquet").sort("profile", "method", "seed_index")
    name = raw["profiles"]["names"][0]
    step, removed = f"{name}, payload step", f"{name}, payload removed"
    assert set(runs["profile"]) == {name, step, removed} and runs.height == 3 * 2 * 2
    for _, at in runs.group_by("profile"):
        assert sorted(zip(at["method"], at["seed_index"], strict=True)) == sorted(
            (m, j) for m in ("manual", OPTIMISED) for j in range(2))
    composite = {label: runs.filter(pl.col("profile") == label)["e_composite"].to_numpy()
                 for label in (name, step, removed)}
    assert np.all(composite[step] != composite[name]) and np.all(composite[removed] != composite[step])
    same = _stage("profiles", tmp, "pl0", "pl0.md", "pl0.json", "pl0figs", inputs=("-", "-"))     # payload_kg 0
    assert same.returncode == 0, same.stderr
    unloaded = pl.read_parquet(tmp / "pl0" / "runs.parquet").sort("profile", "method", "seed_index")
    assert unloaded.equals(runs.filter(pl.col("profile") == name))
    report = (tmp / "pl.md").read_text()
    assert f"| {step} | {OPTIMISED} | manual |" in report and "7.5 kg payload put on at 0.3 s" in report
    assert {p.name for p in (tmp / "plfigs").iterdir()} == {"short_velocity.png", "short_payload_step_velocity.png",
                                                           "short_payload_removed_velocity.png"}
    raw["profiles"]["payload_at_s"] = 0.7                # not within the 0.7 s runs
    (tmp / "late.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    late = _stage("profiles", tmp, "pl2", "pl2.md", "pl2.json", "pl2figs", params="late.yaml", inputs=("-", "-"))
    assert late.returncode == 2 and late.stderr.count("\n") == 1 and "profiles.payload_at_s: 0.7 s" in late.stderr
    assert not (tmp / "pl2.md").exists()


def test_a_stage_refuses_a_tuner_schedule_with_a_hole_in_one_line(tiny):
    tmp, _ = tiny
    raw = _raw(tmp)
    raw["baselines"]["bo_nodes"] = 0                    # the params allow bo, the table has it at 1 of 2 nodes
    raw["robustness"]["schedules"] = ["bo"]
    (tmp / "bo.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    done = _stage("robustness", tmp, "r3", "r3.md", "r3.json", "r3.png", params="bo.yaml")
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith("robustness: robustness.schedules: tuner 'bo' has Q at 1 of the 2 tuned nodes")
    assert not (tmp / "r3.md").exists() and not (tmp / "r3" / "runs.parquet").exists()


def test_wilson_interval():
    from quad.methods.robustness import wilson

    lo, hi = wilson(0, 10)
    assert lo == 0.0 and 0.25 < hi < 0.35           # 0/10: [0, 0.28]
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-3) and hi == pytest.approx(0.7634, abs=1e-3)


def test_paired_runs_give_the_same_table_and_cis_with_one_and_two_workers_and_ray(tiny):
    pytest.importorskip("ray")
    from quad.compare.paired_runs import run_all, table
    from quad.methods.robustness import GROUPS
    from quad.parallel import ExecutorSpec
    from quad.store.q_table import QSchedule

    _, params = tiny
    runs = runs_for(params, {OPTIMISED: QSchedule(_optimised(params))})[:4]     # one group: 2 seeds x 2 methods
    assert {r.method for r in runs} == {OPTIMISED, "manual"} and len({r.labels for r in runs}) == 1
    frames = []
    for spec in (ExecutorSpec("local", 1), ExecutorSpec("local", 2), ExecutorSpec("ray", 2)):
        frames.append(table(run_all(runs, spec, log=lambda line: None)))
    cis = [compare_all(f, GROUPS, [OPTIMISED], ["manual"]) for f in frames]
    assert frames[0]["e_composite"].n_unique() == 4                 # seeds and methods differ
    for f, c in zip(frames[1:], cis[1:], strict=True):
        assert f.equals(frames[0]) and c.equals(cis[0])
