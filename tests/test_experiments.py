"""Experiments in place (issue 14, point 5): `dvc exp run -S` on a parameter that changes what a
rollout is, then back to the first configuration, in a temporary copy of the repo (tiny params).

A: the tiny configuration; B: another swing apex height (a controller parameter, so another
collection). Applying A again restores A's outputs from DVC's cache, and rerunning A's
pipeline simulates nothing: its shards live on in the work folder data/.collect-work/<key>/.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from test_pipeline_e2e import _ran
from tiny_config import REPO, copy_tiny_repo, run_dvc


@pytest.fixture()
def repo(tmp_path) -> Path:
    """A tiny copy with the collect and dataset stages only (and check_params; the stages under test: exp apply checks
    out every stage's outputs)."""
    return copy_tiny_repo(tmp_path, stages=("collect", "dataset"))


_dvc = run_dvc


def _digest(directory: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(directory.iterdir())}


def _outputs(repo: Path) -> tuple[dict[str, str], str]:
    return _digest(repo / "data/rollouts"), hashlib.sha256((repo / "data/dataset.parquet").read_bytes()).hexdigest()


def _work_shards(repo: Path) -> dict[str, int]:
    return {d.name: len(list(d.glob("shard-*.mcap"))) for d in sorted((repo / "data/.collect-work").iterdir())
            if d.is_dir()}


@pytest.mark.slow
def test_exp_run_b_then_apply_a_restores_without_simulating(repo: Path):
    apex = yaml.safe_load((repo / "params.yaml").read_text())["swing"]["apex_height_m"]
    first = _dvc(repo, "exp", "run", "-n", "exp-a")
    assert _ran(first.stdout) == ["check_params", "collect", "dataset"]
    a = _outputs(repo)
    lock_a = yaml.safe_load((repo / "dvc.lock").read_text())["stages"]["collect"]["outs"]
    assert "Data and pipelines are up to date" in _dvc(repo, "status").stdout
    assert len(_work_shards(repo)) == 1

    second = _dvc(repo, "exp", "run", "-n", "exp-b", "-S", f"swing.apex_height_m={apex * 1.25}")
    assert _ran(second.stdout) == ["check_params", "collect", "dataset"]   # the check: any params change
    b = _outputs(repo)
    assert b[0] != a[0] and b[1] != a[1]                      # another controller: other rollouts
    shards = _work_shards(repo)
    assert len(shards) == 2 and set(shards.values()) == {3}  # A's shards were not thrown away

    _dvc(repo, "exp", "apply", "exp-a")                       # back to A: params, lock and outputs
    assert yaml.safe_load((repo / "params.yaml").read_text())["swing"]["apex_height_m"] == apex
    assert _outputs(repo) == a
    assert yaml.safe_load((repo / "dvc.lock").read_text())["stages"]["collect"]["outs"] == lock_a
    assert "Data and pipelines are up to date" in _dvc(repo, "status").stdout

    again = _dvc(repo, "exp", "run", "-n", "exp-a2")     # A's pipeline again: nothing simulated
    if "collect" in _ran(again.stdout):
        run = json.loads((repo / "reports/collect_run.json").read_text())
        assert (run["shards_simulated"], run["shards_kept"]) == (0, 3)
    assert _outputs(repo) == a and _work_shards(repo) == shards

    shown = json.loads(_dvc(repo, "exp", "show", "--json").stdout)
    text = json.dumps(shown)
    assert "reports/collect.json" in text and '"rollouts": 12' in text


def _all_outputs(repo: Path) -> dict[str, str]:
    """sha256 of every file under data/ (the work folder aside) and reports/."""
    files = [p for d in ("data", "reports") for p in sorted((repo / d).rglob("*"))
             if p.is_file() and ".collect-work" not in p.parts]
    return {str(p.relative_to(repo)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


@pytest.mark.slow
def test_a_bad_exp_run_value_stops_before_any_output_is_removed(tmp_path):
    """`dvc exp run -S` with a value that does not validate: the check_params stage, which every stage
    waits for, fails first, so DVC removes no output (the collected rollouts, the git-tracked
    controller report); the bad value stays in params.yaml until `git checkout params.yaml`."""
    repo = copy_tiny_repo(tmp_path, stages=("check_params", "controller_report", "collect", "dataset"))
    _dvc(repo, "repro")
    before = _all_outputs(repo)
    assert {"data/rollouts/index.parquet", "data/dataset.parquet", "reports/controller.md"} <= set(before)
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "PYTHONPATH": str(REPO),
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    for bad, field in (("collect.rollouts=-5", "collect.rollouts"), ("mpc.horizon_steps=abc", "mpc.horizon_steps"),
                       ("mpc.r_weight=0", "mpc.r_weight")):
        done = subprocess.run([sys.executable, "-m", "dvc", "exp", "run", "-S", bad], cwd=repo, capture_output=True,
                              text=True, timeout=600, env=env)
        assert done.returncode != 0, done.stdout
        assert f"check_params: params.yaml: {field}" in done.stdout + done.stderr
        assert "Running stage 'collect'" not in done.stdout and "Running stage 'controller_report'" not in done.stdout
        assert _all_outputs(repo) == {k: v for k, v in before.items() if k != "data/params_checked.txt"}
        subprocess.run(["git", "checkout", "params.yaml"], cwd=repo, check=True)
        _dvc(repo, "checkout")
        assert _all_outputs(repo) == before
    assert "Data and pipelines are up to date" in _dvc(repo, "status").stdout
