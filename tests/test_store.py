"""How rollouts are stored: the jobs API, verified resume, one owner per directory, own temporary
files only, reproducible bytes, and the collect stage's one source list."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
import pytest
import yaml
from tiny_config import REPO, tiny_raw, write_tiny

from quad.config import params_from_dict
from quad.parallel import ExecutorSpec
from quad.sources import (
    COLLECT_DEPS,
    COLLECT_DRIVER_SOURCES,
    PACKAGE,
    PARAMS_STAMP,
    ROBUST_COLLECT_DEPS,
    ROLLOUT_SOURCES,
)
from quad.store.lock import DirectoryLock, DirectoryLockedError, lock_path
from quad.store.rollout_jobs import INDEX_SCHEMA, RolloutJob, RolloutMeta
from quad.store.shards import CollectionError, simulate_jobs
from quad.study.collect import collect, collect_jobs, shard_name
from quad.study.dataset import build_dataset

QUIET = {"log": lambda line: None}


def _params(**collect_fields):
    return params_from_dict(tiny_raw(**{"rollouts": 4, "shard_size": 2, "duration_s": 0.2, **collect_fields}))


def _files(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir()) if p.is_file()}


# ----------------------------------------------------------------------------- one source list


def test_collect_sources_agree_with_dvc_yaml_and_the_imports():
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    stage = stages["collect"]
    assert stage["deps"] == [PARAMS_STAMP, *COLLECT_DEPS]
    assert stages["robust_collect"]["deps"] == [PARAMS_STAMP, *ROBUST_COLLECT_DEPS]
    assert "persist" not in json.dumps(stage["outs"])
    for rel in (*ROLLOUT_SOURCES, *COLLECT_DRIVER_SOURCES):
        assert (PACKAGE / rel).exists(), rel
    # every quad module the collect stage loads is in one of the lists (but the config sections of
    # other stages, whose collect parameters dvc.yaml lists at leaf level)
    code = ("import sys; sys.argv = ['x']; import quad.study.collect, quad.stage;"
            "print('\\n'.join(m.__file__ for n, m in sys.modules.items() if n.startswith('quad') and m.__file__))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    listed = [PACKAGE / rel for rel in (*ROLLOUT_SOURCES, *COLLECT_DRIVER_SOURCES)]
    exempt = {PACKAGE / "config" / name for name in ("__init__.py", "study.py", "tree.py", "robust.py", "adaptive.py",
                                                      "commands.py", "sensed.py")}  # checks: check_params runs them
    for file in map(Path, loaded):
        if file in exempt or file.stat().st_size == 0:          # empty package markers
            continue
        assert any(file == p or p in file.parents for p in listed), f"{file} is loaded by collect but not listed"


def test_rollout_meta_is_the_index_schema_and_the_mcap_keys():
    job = RolloutJob(3, tuple(range(1, 13)), 0.1, -0.2, 7, 0.5)
    meta = RolloutMeta(**vars(job), fingerprint="f", status="ok", every_ticks=13)
    assert RolloutMeta.from_record(json.loads(json.dumps(meta.to_record()))) == meta
    assert meta.job() == job
    assert set(meta.index_row("s")) == set(INDEX_SCHEMA)
    with pytest.raises(ValueError, match="q must be 12 finite"):
        RolloutJob(0, (1.0,) * 11, 0.0, 0.0, 0, 1.0)


# ----------------------------------------------------------------------------- bytes and resume


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A 4-rollout collection straight into a folder (1 worker): (params, folder, its files)."""
    out = tmp_path_factory.mktemp("tiny") / "rollouts"
    params = _params()
    collect(params, out, **QUIET)
    return params, out, _files(out)


def test_two_collections_give_byte_identical_shards_and_index(tmp_path, tiny):
    _, _, files = tiny
    out = tmp_path / "rollouts"
    summary, run = collect(_params(workers=2), out, work_root=tmp_path / "work", **QUIET)
    assert _files(out) == {k: v for k, v in files.items() if k != "shards.json"}   # the assembled output
    assert (summary.rollouts, run.shards_simulated) == (4, 2) and run.hosts  # measurements go to the run report
    index = pl.read_parquet(out / "index.parquet")
    assert "wall_s" not in index.columns and dict(index.schema) == INDEX_SCHEMA


def test_a_fifo_in_place_of_a_kept_shard_is_moved_aside_not_read(tmp_path, tiny):
    """A FIFO with a recorded hash is never opened for reading (that would block): it is a corrupt
    shard, moved aside and simulated again, and the output is the same bytes."""
    params, _, files = tiny
    out = tmp_path / "rollouts"
    out.mkdir()
    for name, data in files.items():
        (out / name).write_bytes(data)
    (out / shard_name(1)).unlink()
    os.mkfifo(out / shard_name(1))
    lines = []
    _, run = collect(params, out, log=lines.append)
    assert (run.shards_kept, run.shards_simulated, run.shards_corrupt) == (1, 1, 1)
    assert any("shard-00001.mcap" in line and "FIFO" in line for line in lines), lines
    assert (out / shard_name(1)).read_bytes() == files[shard_name(1)]
    assert (out / "index.parquet").read_bytes() == files["index.parquet"]

def test_corrupt_kept_shard_is_resimulated_and_foreign_partials_survive(tmp_path, tiny):
    params, _, files = tiny
    out = tmp_path / "rollouts"
    out.mkdir()
    for name, data in files.items():
        (out / name).write_bytes(data)
    flipped = bytearray(files[shard_name(1)])
    flipped[len(flipped) // 2] ^= 0xFF                               # a byte inside a chunk
    (out / shard_name(1)).write_bytes(bytes(flipped))
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    gone = subprocess.Popen(["true"])
    gone.wait()
    foreign = [out / "shard-00000.mcap.partial", out / "notes.partial",
               out / f"shard-00001.mcap.{sleeper.pid}.partial"]       # a live writer's
    own_dead = out / f"shard-00001.mcap.{gone.pid}.partial"
    try:
        for path in (*foreign, own_dead):
            path.write_bytes(b"x")
        # refused first (another seed): nothing moved, nothing removed
        with pytest.raises(CollectionError, match="another job"):
            collect(_params(seed=5), out, **QUIET)
        assert own_dead.exists() and (out / shard_name(1)).read_bytes() == bytes(flipped)
        lines = []
        _, run = collect(params, out, log=lines.append)
    finally:
        sleeper.kill()
    assert (run.shards_kept, run.shards_simulated, run.shards_corrupt) == (1, 1, 1)
    assert (out / f"{shard_name(1)}.corrupt").read_bytes() == bytes(flipped)
    assert any("moved aside as shard-00001.mcap.corrupt" in line for line in lines)
    assert all(p.exists() for p in foreign) and not own_dead.exists()
    assert (out / shard_name(1)).read_bytes() == files[shard_name(1)]
    assert (out / "index.parquet").read_bytes() == files["index.parquet"]


def test_growing_job_lists_keep_finished_shards(tmp_path):
    """A tuner's batches: 3 jobs, then 5 in the same folder == 5 at once, shard for shard."""
    params = _params()
    jobs = collect_jobs(_params(rollouts=5))
    spec = ExecutorSpec("local", workers=1)
    grown = tmp_path / "grown"
    first = simulate_jobs(params, jobs[:3], grown, spec=spec, shard_size=2, **QUIET)
    assert first.index["rollout_id"].to_list() == [0, 1, 2]
    three = _files(grown)
    again = simulate_jobs(params, jobs, grown, spec=spec, shard_size=2, **QUIET)
    assert (again.summary.shards_kept, again.summary.shards_simulated, again.summary.shards_resized) == (1, 2, 1)
    once = tmp_path / "once"
    simulate_jobs(params, jobs, once, spec=spec, shard_size=2, **QUIET)
    assert _files(grown) == _files(once)
    # asking for fewer is fine (the index lists those asked), asking for other jobs under known ids is not
    fewer = simulate_jobs(params, jobs[:2], grown, spec=spec, shard_size=2, **QUIET)
    assert fewer.index["rollout_id"].to_list() == [0, 1] and fewer.summary.shards_simulated == 0
    back = simulate_jobs(params, jobs[:3], grown, spec=spec, shard_size=2, **QUIET)  # the tail shrinks again
    assert back.summary.shards_resized == 1
    kept_apart = ("shard-00002.mcap", "shards.json")                # left alone: asked for by no job now
    assert {k: v for k, v in _files(grown).items() if k not in kept_apart} == {
        k: v for k, v in three.items() if k != "shards.json"}        # the bytes: the jobs, not the history
    other = RolloutJob(1, (5.0,) * 12, 0.1, 0.0, 1, 0.2)
    with pytest.raises(CollectionError, match="rollout 1 was simulated for another job"):
        simulate_jobs(params, [jobs[0], other], grown, spec=spec, shard_size=2, **QUIET)
    with pytest.raises(CollectionError, match="shards of 2 rollouts, asked for 3"):
        simulate_jobs(params, jobs, grown, spec=spec, shard_size=3, **QUIET)


def test_dataset_refuses_other_fingerprints(tmp_path, tiny):
    params, source, _ = tiny
    raw = tiny_raw(rollouts=4, shard_size=2, duration_s=0.2)
    raw["stance"]["kd_N_s_per_m"] *= 2
    with pytest.raises(ValueError, match=r"index.parquet: 4 of 4 rollouts have fingerprint .* rerun the collect"):
        build_dataset(params_from_dict(raw), source, workers=1)
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    for name, data in _files(source).items():
        (mixed / name).write_bytes(data)
    index = pl.read_parquet(mixed / "index.parquet")
    index.with_columns(pl.when(pl.col("rollout_id") == 2).then(pl.lit("0" * 16)).otherwise(pl.col("fingerprint"))
                       .alias("fingerprint")).write_parquet(mixed / "index.parquet")
    with pytest.raises(ValueError, match=r"1 of 4 rollouts have fingerprint 0000000000000000"):
        build_dataset(params, mixed, workers=1)


# ----------------------------------------------------------------------------- one owner


def test_stale_lock_of_a_dead_process_is_taken_over(tmp_path):
    gone = subprocess.Popen(["true"])
    gone.wait()
    lock_path(tmp_path / "d").write_text(json.dumps({"pid": gone.pid, "host": "h", "started": "s"}) + "\n")
    lines = []
    with DirectoryLock(tmp_path / "d", stage="collect", log=lines.append):
        assert json.loads(lock_path(tmp_path / "d").read_text())["pid"] == os.getpid()
        with pytest.raises(DirectoryLockedError, match=rf"pid {os.getpid()} on .*, started 20"):
            DirectoryLock(tmp_path / "d", stage="collect").acquire()
    assert len(lines) == 1 and "stale lock" in lines[0] and f"pid {gone.pid} on h" in lines[0]
    assert not lock_path(tmp_path / "d").exists()


def test_second_collect_on_a_directory_fails_at_once_naming_the_holder(tmp_path):
    params_path = write_tiny(tmp_path / "params.yaml", rollouts=200, shard_size=2, duration_s=1.0)
    out, work = tmp_path / "rollouts", tmp_path / "work"
    args = [str(out), str(work), str(tmp_path / "c.json"), str(tmp_path / "r.json")]
    first = subprocess.Popen([sys.executable, str(REPO / "stages/collect.py"), str(params_path), *args],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while not (lock_path(out).exists() and lock_path(out).read_text().strip()):
            assert first.poll() is None and time.monotonic() < deadline, first.communicate()
            time.sleep(0.05)
        os.killpg(first.pid, signal.SIGSTOP)          # held, lock and all: it cannot finish while we look
        for other in (params_path, write_tiny(tmp_path / "other.yaml", rollouts=200, shard_size=2, seed=3)):
            start = time.monotonic()
            done = subprocess.run([sys.executable, str(REPO / "stages/collect.py"), str(other), *args],
                                  capture_output=True, text=True, timeout=60)
            assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
            line, = done.stderr.strip().splitlines()
            assert f"in use by another collect run (pid {first.pid} on " in line and ", started 20" in line
            assert time.monotonic() - start < 20                           # an import and a refusal, no work
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait()
    assert not (tmp_path / "c.json").exists()                   # the refused runs wrote nothing


# (stage script, its arguments with OUT for the directory it owns): the inputs need not exist, the
# lock is taken before anything is read.
DIRECTORY_OWNERS = {
    "train": ["P", "ds.parquet", "model.npz", "OUT", "m.json", "loss.csv"],
    "baselines": ["P", "grid.parquet", "OUT", "curves.csv"],
    "refine": ["P", "ds.parquet", "grid.parquet", "ens", "opt.parquet", "OUT", "ref.parquet", "m.json", "c.csv"],
    "validate": ["P", "opt.parquet", "ens", "tuned.parquet", "curves.parquet", "OUT", "r.md", "m.json", "figs",
                 "red.csv", "-", "-"],
    "profiles": ["P", "opt.parquet", "OUT", "r.md", "m.json", "figs", "refined.parquet", "tuned.parquet"],
    "robustness": ["P", "opt.parquet", "OUT", "r.md", "m.json", "fig.png", "refined.parquet", "tuned.parquet"],
    "robust_refine": ["P", "ds.parquet", "model.npz", "q.parquet", "OUT", "refined.parquet", "refined.npz", "m.json"],
    "robust_baselines": ["P", "q.parquet", "OUT"],
    "robust_validate": ["P", "q.parquet", "refined.parquet", "offset.parquet", "opt.parquet", "ref.parquet", "-",
                        "tuned.parquet", "OUT", "r.md", "m.json"],
    "adaptive_validate": ["P", "q.parquet", "refined.parquet", "adaptive.parquet", "OUT", "r.md", "m.json"],
    "sensed_validate": ["P", "offset.parquet", "adaptive.parquet", "OUT", "r.md", "m.json", "latency.csv"],
}
# The journaled stages' work folders (the stage scripts' WORK_DIR, relative to the repo root): the
# same rule, the folder named by the script.
WORK_FOLDER_OWNERS = {
    "robust_offset": ("data/.robust_offset-work", ["P", "q.parquet", "offset.parquet", "m.json"]),
    "adaptive_tune": ("data/.adaptive_tune-work", ["P", "q.parquet", "model.npz", "adaptive.parquet", "m.json"]),
}


def _refused_while_held(tmp_path: Path, stage: str, out: Path, args: list[str]) -> None:
    out.mkdir(parents=True)
    (out / "kept.txt").write_text("earlier output\n")
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    with DirectoryLock(out, stage=stage):
        done = subprocess.run([sys.executable, str(REPO / f"stages/{stage}.py"), *args], capture_output=True,
                              text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    line, = done.stderr.strip().splitlines()
    assert f"in use by another {stage} run (pid {os.getpid()} on " in line
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before     # nothing written beside
    assert _files(out) == {"kept.txt": b"earlier output\n"}


@pytest.mark.parametrize("stage", sorted(DIRECTORY_OWNERS))
def test_every_stage_that_writes_a_directory_refuses_one_in_use(tmp_path, stage):
    out = tmp_path / "out"
    args = [str(out) if a == "OUT" else str(tmp_path / a) for a in DIRECTORY_OWNERS[stage]]
    _refused_while_held(tmp_path, stage, out, args)


@pytest.mark.parametrize("stage", sorted(WORK_FOLDER_OWNERS))
def test_every_journaled_stage_refuses_its_work_folder_in_use(tmp_path, stage):
    import runpy

    work, args = WORK_FOLDER_OWNERS[stage]
    assert runpy.run_path(str(REPO / f"stages/{stage}.py"))["WORK_DIR"] == work
    _refused_while_held(tmp_path, stage, tmp_path / work, [str(tmp_path / a) for a in args])


def test_every_stage_with_an_output_folder_or_a_work_folder_is_checked():
    """A stage script that writes a folder (dvc.yaml: a folder among its outs) or keeps a work folder
    is in one of the two tables above."""
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    folders = {name for name, st in stages.items()
               for out in st.get("outs", []) if not Path(out if isinstance(out, str) else next(iter(out))).suffix}
    journaled = {path.stem for path in (REPO / "stages").glob("*.py") if "WORK_DIR" in path.read_text()}
    assert folders - {"collect", "robust_collect"} <= set(DIRECTORY_OWNERS)    # collect's: tested above
    assert journaled == set(WORK_FOLDER_OWNERS)
