"""Stage collect: same tables whatever the executor; kill and resume; per-rollout and per-worker faults."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from tiny_config import REPO, tiny_raw, write_tiny

from quad.config import ConfigError, load_params, params_from_dict
from quad.sim.rollout import rollout
from quad.study.collect import CollectionError, collect, shard_name
from quad.study.dataset import build_dataset


def _params(**collect_fields):
    return params_from_dict(tiny_raw(**collect_fields))


def _tables(out_dir: Path, params) -> tuple[pl.DataFrame, pl.DataFrame]:
    """(index, dataset)."""
    index = pl.read_parquet(out_dir / "index.parquet")
    return index, build_dataset(params, out_dir, workers=1)


@pytest.fixture(scope="module")
def clean_run(tmp_path_factory):
    """An uninterrupted 1-worker run: the tables every other run must reproduce."""
    out = tmp_path_factory.mktemp("clean") / "rollouts"
    params = _params()
    summary, _ = collect(params, out, log=lambda line: None)
    assert summary.rollouts == 12 and summary.error == 0
    return params, _tables(out, params)


def test_two_workers_give_the_same_tables(tmp_path, clean_run):
    params, (index, dataset) = clean_run
    out = tmp_path / "rollouts"
    collect(_params(workers=2, shard_size=3), out, log=lambda line: None)
    index2, dataset2 = _tables(out, params)
    # other shard size: same rollouts, other shard names
    assert index2.drop("shard").equals(index.drop("shard"))
    assert dataset2.equals(dataset)


@pytest.mark.slow
def test_ray_gives_the_same_tables(tmp_path, clean_run):
    params, (index, dataset) = clean_run
    out = tmp_path / "rollouts"
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    collect(_params(executor="ray", workers=2), out, log=lambda line: None)
    index2, dataset2 = _tables(out, params)
    assert index2.equals(index)
    assert dataset2.equals(dataset)


def _stage(params_path: Path, out: Path) -> subprocess.Popen:
    """The collect stage script: out assembled from the work folder out.parent / 'work'."""
    env = {**os.environ, "DVC_NO_ANALYTICS": "1"}
    return subprocess.Popen([sys.executable, str(REPO / "stages/collect.py"), str(params_path), str(out),
                             str(out.parent / "work"), str(out.parent / "collect.json"),
                             str(out.parent / "collect_run.json")], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_for_shards(out: Path, n: int, proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    """Wait until the stage's work folder holds n finished shards."""
    deadline = time.monotonic() + timeout_s
    while len(list(out.parent.glob("work/*/shard-*.mcap"))) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no shard appeared"
        time.sleep(0.05)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killed_run_resumes_to_the_same_tables(tmp_path, clean_run, sig):
    params, (index, dataset) = clean_run
    params_path = write_tiny(tmp_path / "params.yaml", shard_size=2)
    out = tmp_path / "rollouts"
    proc = _stage(params_path, out)
    _wait_for_shards(out, 1, proc)
    os.killpg(proc.pid, sig)  # the driver and its workers, in the middle of the run
    proc.wait(timeout=60)
    finished = sorted(p.name for p in out.parent.glob("work/*/shard-*.mcap"))
    assert 1 <= len(finished) < 6
    rerun = _stage(params_path, out)
    _, err = rerun.communicate(timeout=300)
    assert rerun.returncode == 0, err
    assert f"{len(finished)} shards kept" in err
    index2, dataset2 = _tables(out, params)
    assert index2.drop("shard").equals(index.drop("shard")) and dataset2.equals(dataset)


def test_sigint_stops_cleanly_and_says_how_to_resume(tmp_path):
    params_path = write_tiny(tmp_path / "params.yaml", shard_size=2)
    out = tmp_path / "rollouts"
    proc = _stage(params_path, out)
    _wait_for_shards(out, 1, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "interrupted" in err and "Run the same command again" in err
    assert not list(out.parent.glob("work/*/*.partial"))


def test_partial_shard_is_not_taken_for_a_finished_one(tmp_path, clean_run):
    """A shard left under its temporary name by a dead writer is removed and simulated again."""
    params, (index, _) = clean_run
    out = tmp_path / "rollouts"
    collect(params, out, log=lambda line: None)
    proc = subprocess.Popen(["true"])
    proc.wait()                                      # a pid that is gone
    (out / shard_name(1)).rename(out / f"{shard_name(1)}.{proc.pid}.partial")
    lines = []
    _, run = collect(params, out, log=lines.append)
    assert run.shards_kept == 2 and run.shards_simulated == 1
    assert any(f"removing shard-00001.mcap.{proc.pid}.partial" in line for line in lines)
    assert pl.read_parquet(out / "index.parquet").equals(index)


def test_shard_of_other_params_is_refused_not_overwritten(tmp_path):
    out = tmp_path / "rollouts"
    collect(_params(), out, log=lambda line: None)
    before = (out / shard_name(0)).read_bytes()
    with pytest.raises(CollectionError, match=r"shard-00000.mcap: rollout 0 was simulated for another job"):
        collect(_params(seed=7), out, log=lambda line: None)
    raw = tiny_raw()
    raw["swing"]["apex_height_m"] *= 1.1
    with pytest.raises(CollectionError, match=r"shard-00000.mcap: simulated under other parameters or robot files"):
        collect(params_from_dict(raw), out, log=lambda line: None)
    assert (out / shard_name(0)).read_bytes() == before


def test_shard_of_other_code_is_refused(tmp_path, monkeypatch):
    """Same params, different simulation code (here: another code fingerprint): not reused."""
    from quad.store import shards

    out = tmp_path / "rollouts"
    collect(_params(), out, log=lambda line: None)
    before = (out / shard_name(0)).read_bytes()
    monkeypatch.setattr(shards, "code_fingerprint", lambda: "edited-controller")
    with pytest.raises(CollectionError, match=r"rollouts: shards simulated by other code \(code fingerprint \w+ "
                                              r"!= edited-controller\)"):
        collect(_params(), out, log=lambda line: None)
    assert (out / shard_name(0)).read_bytes() == before


def test_code_fingerprint_follows_the_simulation_sources(tmp_path):
    """The hash reads the listed sources: editing one (in a copy of the package) changes it."""
    import shutil

    from quad.sources import PACKAGE
    from quad.store.rollout_jobs import code_fingerprint

    copy = tmp_path / "quad"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    original = code_fingerprint(copy)
    assert original == code_fingerprint(PACKAGE)
    gains = copy / "control" / "wbic" / "kernel.py"
    gains.write_text(gains.read_text() + "\n# edited\n")
    assert code_fingerprint(copy) != original


def _flaky_rollout(**kwargs):
    """Rollout whose command vx decides: raise, return NaN, or simulate."""
    vx = kwargs["command_xy"][0]
    if vx == FAIL_VX[0]:
        raise RuntimeError("injected failure")
    result = rollout(**kwargs)
    if vx == FAIL_VX[1]:
        result.state[3, 0] = np.nan
    return result


FAIL_VX: list[float] = []


def test_failing_rollouts_are_recorded_not_fatal(tmp_path, clean_run):
    params, (index, _) = clean_run
    FAIL_VX[:] = [index["vx"][2], index["vx"][5]]
    out = tmp_path / "rollouts"
    summary, _ = collect(params, out, rollout_fn=_flaky_rollout, log=lambda line: None)
    assert (summary.rollouts, summary.error) == (12, 2)
    got = pl.read_parquet(out / "index.parquet")
    bad = got.filter(pl.col("status") == "error")
    assert bad["rollout_id"].to_list() == [2, 5]
    assert bad["error"].to_list()[0] == "RuntimeError: injected failure"
    assert bad["error"].to_list()[1].startswith("non-finite state at t = ")
    good = got.filter(pl.col("status") != "error")
    assert good.equals(index.filter(~pl.col("rollout_id").is_in([2, 5])))
    dataset = build_dataset(params, out, workers=1)
    assert sorted(set(range(12)) - set(dataset["rollout_id"].to_list())) == [2, 5]


def _dies_once(**kwargs):
    """Kills its worker process the first time it runs rollout 4 (a marker file remembers)."""
    marker = Path(os.environ["QUAD_TEST_MARKER"])
    if kwargs["command_xy"][0] == DIE_VX[0] and not marker.exists():
        marker.write_text("died")
        os._exit(1)
    return rollout(**kwargs)


DIE_VX: list[float] = []


def test_dead_worker_has_its_shard_retried(tmp_path, clean_run, monkeypatch):
    params, (index, dataset) = clean_run
    DIE_VX[:] = [index["vx"][4]]
    monkeypatch.setenv("QUAD_TEST_MARKER", str(tmp_path / "marker"))
    out = tmp_path / "rollouts"
    summary, run = collect(_params(workers=2), out, rollout_fn=_dies_once, log=lambda line: None)
    assert (tmp_path / "marker").exists() and run.retried >= 1 and summary.error == 0
    index2, dataset2 = _tables(out, params)
    assert index2.equals(index) and dataset2.equals(dataset)


def test_bad_collect_config_is_rejected(tmp_path):
    for field, value, match in (("executor", "dask", "collect.executor"), ("rollouts", 0, "collect.rollouts"),
                                ("vx_range_mps", [0.5, 0.1], "collect.vx_range_mps")):
        with pytest.raises(ConfigError, match=match):
            _params(**{field: value})
    path = write_tiny(tmp_path / "params.yaml", shard_size=-1)
    done = subprocess.run([sys.executable, str(REPO / "stages/collect.py"), str(path), str(tmp_path / "r"),
                           str(tmp_path / "w"), str(tmp_path / "c.json"), str(tmp_path / "run.json")],
                          capture_output=True, text=True)
    assert done.returncode == 2 and "collect.shard_size" in done.stderr and "Traceback" not in done.stderr
    assert load_params(REPO / "params.yaml").collect.rollouts == 45000
