"""Stage baselines: deterministic for any worker count, resumable after SIGKILL, bad params refused."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time

import polars as pl
import pytest
import yaml
from tiny_config import REPO, tiny_raw

from quad.config import ConfigError, params_from_dict
from quad.methods.baselines import nodes_for, run_baselines


def _params(**baselines):
    raw = tiny_raw()
    raw["baselines"].update({"tuners": ["random", "cmaes", "bo"], **baselines})
    return params_from_dict(raw)


def test_same_tables_with_one_and_two_workers(tmp_path):
    p1 = _params()
    p2 = dataclasses.replace(p1, baselines=dataclasses.replace(p1.baselines, workers=2))
    a = run_baselines(p1, pl.DataFrame(), tmp_path / "a", log=lambda line: None)
    b = run_baselines(p2, pl.DataFrame(), tmp_path / "b", log=lambda line: None)
    assert a[0].equals(b[0]) and a[1].equals(b[1])
    assert set(a[0]["tuner"]) == {"random", "cmaes", "bo"}
    assert a[0].filter(pl.col("tuner") == "bo").height == 1                 # bo_nodes = 1
    assert a[0]["rollouts_used"].to_list() == [4] * a[0].height
    assert nodes_for(p1) == [(0.0, 0.0), (0.6, 0.0)]


def test_killed_and_rerun_gives_the_uninterrupted_tables(tmp_path):
    raw = tiny_raw()
    raw["baselines"].update(tuners=["random", "cmaes"], budget=8, batch=1)
    params_path = tmp_path / "params.yaml"
    params_path.write_text(yaml.safe_dump(raw, sort_keys=False))
    args = [sys.executable, str(REPO / "stages/baselines.py"), str(params_path), str(tmp_path / "grid.parquet")]
    pl.DataFrame().write_parquet(tmp_path / "grid.parquet")
    whole = subprocess.run([*args, str(tmp_path / "whole"), str(tmp_path / "whole.csv")], capture_output=True,
                           text=True)
    assert whole.returncode == 0, whole.stderr
    proc = subprocess.Popen([*args, str(tmp_path / "cut"), str(tmp_path / "cut.csv")], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    folder = tmp_path / "cut/evaluations"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(folder.glob("round-*/index.parquet"))) < 3:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (tmp_path / "cut/tuned_q.parquet").exists()
    again = subprocess.run([*args, str(tmp_path / "cut"), str(tmp_path / "cut.csv")], capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    for name in ("tuned_q.parquet", "curves.parquet"):
        assert pl.read_parquet(tmp_path / "whole" / name).equals(pl.read_parquet(tmp_path / "cut" / name))


@pytest.mark.parametrize("section,field,value,match", [
    ("baselines", "tuners", ["grid_search"], "baselines.tuners"),
    ("baselines", "budget", 0, "baselines.budget"),
    ("baselines", "nodes_vx_mps", [0.35], "baselines.nodes_vx_mps"),
    ("validate", "seeds", 0, "validate.seeds"),
])
def test_bad_params_name_the_field(section, field, value, match):
    raw = tiny_raw()
    raw[section][field] = value
    with pytest.raises(ConfigError, match=match):
        params_from_dict(raw)


def test_stage_with_bad_params_exits_2_and_keeps_outputs(tmp_path):
    raw = tiny_raw()
    raw["baselines"]["tuners"] = ["nope"]
    params_path = tmp_path / "params.yaml"
    params_path.write_text(yaml.safe_dump(raw, sort_keys=False))
    curves = tmp_path / "curves.csv"
    curves.write_text("previous")
    done = subprocess.run([sys.executable, str(REPO / "stages/baselines.py"), str(params_path),
                           str(tmp_path / "grid.parquet"), str(tmp_path / "out"), str(curves)],
                          capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "baselines.tuners" in done.stderr
    assert curves.read_text() == "previous" and not (tmp_path / "out").exists()


def test_ray_gives_the_local_tables(tmp_path):
    pytest.importorskip("ray")
    local = _params(tuners=["random", "cmaes"])
    ray_params = dataclasses.replace(local, collect=dataclasses.replace(local.collect, executor="ray"),
                                     baselines=dataclasses.replace(local.baselines, workers=2))
    a = run_baselines(local, pl.DataFrame(), tmp_path / "a", log=lambda line: None)
    b = run_baselines(ray_params, pl.DataFrame(), tmp_path / "b", log=lambda line: None)
    assert a[0].equals(b[0]) and a[1].equals(b[1])
