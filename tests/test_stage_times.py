"""The stages' wall-time record (QUAD_STAGE_TIMES, quad.stage) and bench/bench_stages.py's use of it."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import yaml

from quad.stage import run_stage

REPO = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location("bench_stages", REPO / "bench" / "bench_stages.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _ok(arg):
    return None


def _refused(arg):
    raise ValueError(f"bad input {arg}")


def test_a_stage_that_ends_well_records_its_time_and_one_that_fails_does_not(tmp_path, monkeypatch):
    record = tmp_path / "new" / "times.jsonl"
    monkeypatch.setenv("QUAD_STAGE_TIMES", str(record))
    assert run_stage("first", _ok, "usage: first A", ["1"]) == 0
    assert run_stage("second", _refused, "usage: second A", ["1"]) == 2
    assert run_stage("third", _ok, "usage: third A", ["1"]) == 0
    lines = [json.loads(line) for line in record.read_text().splitlines()]
    assert [e["stage"] for e in lines] == ["first", "third"]
    assert all(e["wall_s"] >= 0 and e["end_utc"].endswith("Z") for e in lines)
    assert list(_bench().read_times(record)) == ["first", "third"]


def test_without_the_variable_nothing_is_written_and_an_unwritable_record_is_one_warning(tmp_path, monkeypatch,
                                                                                            capsys):
    monkeypatch.delenv("QUAD_STAGE_TIMES", raising=False)
    monkeypatch.chdir(tmp_path)
    assert run_stage("first", _ok, "usage: first A", ["1"]) == 0
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "folder").mkdir()
    monkeypatch.setenv("QUAD_STAGE_TIMES", str(tmp_path / "folder"))          # a folder: cannot be appended to
    assert run_stage("first", _ok, "usage: first A", ["1"]) == 0
    assert "first: could not record its time in" in capsys.readouterr().err


def test_the_reduced_study_scales_each_count_and_keeps_a_working_minimum():
    bench = _bench()
    full = yaml.safe_load((REPO / "params.yaml").read_text())
    reduced = bench.scaled_params(full, 0.1)
    assert reduced["collect"]["rollouts"] == round(full["collect"]["rollouts"] * 0.1)
    assert reduced["validate"]["seeds"] == max(2, round(full["validate"]["seeds"] * 0.1))
    assert reduced["baselines"]["budget"] == max(24, round(full["baselines"]["budget"] * 0.1))
    assert reduced["controller_report"]["duration_s"] == 1.0
    assert reduced["robust"]["offset"]["generations"] == 2 and reduced["adaptive"]["tune"]["generations"] == 2
    assert bench.scaled_params(full, 1.0) == full
    assert full["collect"]["rollouts"] == 45000                                    # the input is not edited
