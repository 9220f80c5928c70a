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

from quad.config import params_from_dict, q_from_set
from quad.pipeline.collect import Q_COLUMNS
from quad.pipeline.optimise import QSchedule
from quad.pipeline.paired_runs import OPTIMISED, compare
from quad.pipeline.robustness import runs_for
from tests.tiny_config import REPO, tiny_raw


def _raw(tmp_path):
    raw = tiny_raw()
    raw["robustness"].update(baselines=["manual"], commands_vx_mps=[0.7], commands_vy_mps=[0.0], payload_kg=[0.0, 5.0],
                             friction_coefficient=[0.3], push_impulse_Ns=[30.0], duration_s=0.5, seeds=2, workers=1)
    raw["sim"]["disturbance"].update(push_time_s=0.2)
    profile = tmp_path / "short.csv"
    profile.write_text("t_s,vx_mps,vy_mps\n0,0,0\n0.2,0.7,0\n0.5,0,0.2\n")
    raw["profiles"].update(names=[str(profile)], baselines=["manual"], duration_s=0.7, seeds=2, workers=1)
    return raw


def _optimised(params) -> pl.DataFrame:
    q = np.array(q_from_set(params, "reference"))
    return pl.DataFrame([{"node_vx": vx, "node_vy": vy, **dict(zip(Q_COLUMNS, (q * (1 + vx)).tolist(), strict=True))}
                         for vx in (0.0, 0.7) for vy in (0.0, 0.2)])


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("adapt")
    raw = _raw(tmp)
    (tmp / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    params = params_from_dict(raw)
    _optimised(params).write_parquet(tmp / "optimised_q.parquet")
    return tmp, params


def test_runs_are_paired_and_disturbed_one_kind_at_a_time(tiny):
    _, params = tiny
    runs = runs_for(params, QSchedule(_optimised(params)))
    assert len(runs) == 4 * 1 * 2 * 2                       # levels x commands x seeds x methods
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
        assert {m for m, _ in methods} == {OPTIMISED, "manual"} and len({s for _, s in methods}) == 1


def test_compare_refuses_unpaired_seeds():
    frame = pl.DataFrame({"g": ["a"] * 3, "method": [OPTIMISED, OPTIMISED, "manual"], "seed_index": [0, 1, 0],
                          "fell": [False] * 3, "e_composite": [1.0, 2.0, 3.0]})
    with pytest.raises(ValueError, match="not paired"):
        compare(frame, ["g"], "manual")


def _stage(name, tmp, *outs, params="params.yaml"):
    cmd = [sys.executable, str(REPO / "stages" / f"{name}.py"), str(tmp / params),
           str(tmp / "optimised_q.parquet"), *[str(tmp / o) for o in outs]]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=env, timeout=300)


def test_robustness_stage_writes_table_report_metrics_and_plot(tiny):
    tmp, _ = tiny
    done = _stage("robustness", tmp, "rob", "rob.md", "rob.json", "figs/rob.png")
    assert done.returncode == 0, done.stderr
    runs = pl.read_parquet(tmp / "rob" / "runs.parquet")
    assert runs.height == 16 and set(runs["kind"]) == {"payload_kg", "friction_coefficient", "push_impulse_Ns"}
    assert runs["e_composite"].is_finite().all()
    m = json.loads((tmp / "rob.json").read_text())
    entry = m["payload_kg"]["5"]
    assert set(entry["fall_rate"]) == {OPTIMISED, "manual"}
    ci = entry["reduction_vs_manual_pct"]
    assert ci["lo"] <= ci["mean"] <= ci["hi"]
    report = (tmp / "rob.md").read_text()
    assert "| payload_kg | 5 |" in report and "figs/rob.png" in report
    assert (tmp / "figs" / "rob.png").stat().st_size > 0
    # A push moves the robot: the pushed runs differ from the undisturbed ones at the same seed.
    base = runs.filter((pl.col("kind") == "payload_kg") & (pl.col("level") == 0.0)).sort("method", "seed_index")
    push = runs.filter(pl.col("kind") == "push_impulse_Ns").sort("method", "seed_index")
    assert np.all(push["e_composite"].to_numpy() > base["e_composite"].to_numpy())


def test_profiles_stage_writes_comparison_and_velocity_figures(tiny):
    tmp, _ = tiny
    done = _stage("profiles", tmp, "prof", "prof.md", "prof.json", "pfigs")
    assert done.returncode == 0, done.stderr
    runs = pl.read_parquet(tmp / "prof" / "runs.parquet")
    assert runs.height == 4 and sorted(runs["method"].unique()) == ["manual", OPTIMISED]
    m = json.loads((tmp / "prof.json").read_text())
    (name,) = m
    assert m[name]["vs_manual"]["seeds"] == 2
    assert list((tmp / "pfigs").glob("*_velocity.png"))
    bad = dict(_raw(tmp))
    bad["profiles"] = {**bad["profiles"], "names": ["zigzag"]}
    (tmp / "bad.yaml").write_text(yaml.safe_dump(bad, sort_keys=False))
    done = _stage("profiles", tmp, "p2", "p2.md", "p2.json", "f2", params="bad.yaml")
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "profiles.names" in done.stderr
    assert not (tmp / "p2.md").exists()


def test_wilson_interval():
    from quad.pipeline.robustness import wilson

    lo, hi = wilson(0, 10)
    assert lo == 0.0 and 0.25 < hi < 0.35           # 0/10: [0, 0.28]
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-3) and hi == pytest.approx(0.7634, abs=1e-3)
