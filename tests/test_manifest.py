"""A rollouts folder that proves itself: collect's manifest, the dataset's checks of it and of the
index against each shard's metadata, and an unusable collect output folder refused before simulating."""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import polars as pl
import pytest
from tiny_config import REPO, tiny_raw, write_tiny

from quad.config import params_from_dict
from quad.sim.rollout import rollout
from quad.stage import run_stage
from quad.study.collect import (
    OUTPUT_MANIFEST_FORMAT,
    OUTPUT_MANIFEST_NAME,
    CollectionError,
    collect,
    shard_name,
    work_key,
    write_output_manifest,
)
from quad.study.dataset import build_dataset

QUIET = {"log": lambda line: None}
SHARDS = [shard_name(0), shard_name(1)]
COLLECT = {"rollouts": 8, "shard_size": 4, "duration_s": 0.2}


def _params():
    return params_from_dict(tiny_raw(**COLLECT))


def _recording_rollout(*, marker_dir: str, **kwargs):
    """rollout(), leaving a file in marker_dir for each call (workers are other processes)."""
    (Path(marker_dir) / f"call-{kwargs['seed']}").write_text("called")
    return rollout(**kwargs)


def _load_dataset_stage():
    spec = importlib.util.spec_from_file_location("dataset_stage", REPO / "stages/dataset.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


DATASET_STAGE = _load_dataset_stage()


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    """A tiny collection assembled from a work folder: (params, params.yaml, root, output folder)."""
    root = tmp_path_factory.mktemp("manifest")
    params = _params()
    params_path = write_tiny(root / "params.yaml", **COLLECT)
    collect(params, root / "rollouts", work_root=root / "work", **QUIET)
    return params, params_path, root, root / "rollouts"


def _copy(source: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "rollouts"
    shutil.copytree(source, folder)
    return folder


def _run_dataset(capsys, params_path: Path, folder: Path, out: Path) -> tuple[int, str]:
    """The dataset stage in this process: (exit status, stderr)."""
    capsys.readouterr()
    status = run_stage("dataset", DATASET_STAGE.main, DATASET_STAGE.__doc__, [str(params_path), str(folder), str(out)])
    return status, capsys.readouterr().err


def _assert_refused(status: int, err: str, out: Path, *needles: str) -> None:
    """Exit 2, one line naming what is wrong, and nothing at (or beside) the dataset output path."""
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and lines[0].startswith("dataset: "), err
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert not list(out.parent.glob(f"{out.name}*")), "the dataset stage wrote something"


def _edit_index(folder: Path, rollout_id: int, column: str, value: float) -> None:
    """Rewrite the index (a valid Parquet) with one value changed."""
    index = pl.read_parquet(folder / "index.parquet")
    index = index.with_columns(pl.when(pl.col("rollout_id") == rollout_id).then(pl.lit(value))
                               .otherwise(pl.col(column)).alias(column))
    index.write_parquet(folder / "index.parquet")


# ----------------------------------------------------------------------------- collect writes it


def test_collect_writes_a_manifest_of_every_shard_and_the_index(collected, tmp_path):
    params, _, root, out = collected
    manifest = json.loads((out / OUTPUT_MANIFEST_NAME).read_text())
    assert manifest["format"] == OUTPUT_MANIFEST_FORMAT
    assert sorted(manifest["files"]) == sorted([*SHARDS, "index.parquet"])
    for name, entry in manifest["files"].items():
        data = (out / name).read_bytes()
        assert entry == {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)}
    assert sorted(p.name for p in out.iterdir()) == sorted([*SHARDS, "index.parquet", OUTPUT_MANIFEST_NAME])
    # a direct run (here: every shard kept, nothing simulated) writes the same manifest
    direct = tmp_path / "direct"
    shutil.copytree(root / "work" / work_key(params), direct)
    (tmp_path / "calls").mkdir()
    recording = functools.partial(_recording_rollout, marker_dir=str(tmp_path / "calls"))
    _, run = collect(params, direct, rollout_fn=recording, **QUIET)
    assert run.shards_simulated == 0 and not list((tmp_path / "calls").iterdir())
    assert (direct / OUTPUT_MANIFEST_NAME).read_bytes() == (out / OUTPUT_MANIFEST_NAME).read_bytes()


def test_untampered_folder_gives_the_dataset(collected, tmp_path, capsys):
    params, params_path, _, out = collected
    dataset = tmp_path / "dataset.parquet"
    status, err = _run_dataset(capsys, params_path, out, dataset)
    assert status == 0 and (out / OUTPUT_MANIFEST_NAME).exists(), err
    frame = pl.read_parquet(dataset)
    assert frame.equals(build_dataset(params, out, workers=1))
    assert frame["rollout_id"].to_list() == list(range(8))
    index = pl.read_parquet(out / "index.parquet")
    assert frame.select("q_vx", "d_vx", "d_vy").equals(
        index.select("q_vx", pl.col("vx").alias("d_vx"), pl.col("vy").alias("d_vy")))


# ----------------------------------------------------------------------------- the index against the shards


def test_edited_q_in_the_index_is_refused(collected, tmp_path, capsys):
    _, params_path, _, out = collected
    folder = _copy(out, tmp_path)
    _edit_index(folder, 5, "q_vx", 12.5)
    dataset = tmp_path / "dataset.parquet"
    status, err = _run_dataset(capsys, params_path, folder, dataset)
    _assert_refused(status, err, dataset, "index.parquet: content differs from the sha256 in manifest.json")
    write_output_manifest(folder)                  # a manifest made again over the edited index
    done = subprocess.run([sys.executable, str(REPO / "stages/dataset.py"), str(params_path), str(folder),
                           str(dataset)], capture_output=True, text=True)
    _assert_refused(done.returncode, done.stderr, dataset, "index.parquet: row 5 (rollout 5), column q_vx: 12.5",
                    "shard-00001.mcap records")


def test_edited_command_in_the_index_is_refused(collected, tmp_path, capsys):
    _, params_path, _, out = collected
    folder = _copy(out, tmp_path)
    _edit_index(folder, 2, "vy", 0.123)
    write_output_manifest(folder)
    dataset = tmp_path / "dataset.parquet"
    status, err = _run_dataset(capsys, params_path, folder, dataset)
    _assert_refused(status, err, dataset, "index.parquet: row 2 (rollout 2), column vy: 0.123",
                    "shard-00000.mcap records")


def test_index_without_a_row_of_a_shard_is_refused(collected, tmp_path, capsys):
    _, params_path, _, out = collected
    folder = _copy(out, tmp_path)
    pl.read_parquet(folder / "index.parquet").filter(pl.col("rollout_id") != 6).write_parquet(
        folder / "index.parquet")
    write_output_manifest(folder)
    dataset = tmp_path / "dataset.parquet"
    status, err = _run_dataset(capsys, params_path, folder, dataset)
    _assert_refused(status, err, dataset, "shard-00001.mcap: rollout 6 is recorded in the shard but in no row")


# ----------------------------------------------------------------------------- the manifest


def test_flipped_byte_in_a_shard_is_refused(collected, tmp_path, capsys):
    _, params_path, _, out = collected
    folder = _copy(out, tmp_path)
    data = bytearray((folder / shard_name(1)).read_bytes())
    data[len(data) // 2] ^= 0xFF
    (folder / shard_name(1)).write_bytes(bytes(data))
    dataset = tmp_path / "dataset.parquet"
    status, err = _run_dataset(capsys, params_path, folder, dataset)
    _assert_refused(status, err, dataset, "shard-00001.mcap: content differs from the sha256 in manifest.json")


def test_missing_manifest_is_refused(collected, tmp_path, capsys):
    _, params_path, _, out = collected
    folder = _copy(out, tmp_path)
    (folder / OUTPUT_MANIFEST_NAME).unlink()
    dataset = tmp_path / "dataset.parquet"
    status, err = _run_dataset(capsys, params_path, folder, dataset)
    _assert_refused(status, err, dataset, "manifest.json: no manifest")


def test_malformed_manifest_is_refused(collected, tmp_path, capsys):
    _, params_path, _, out = collected
    folder = _copy(out, tmp_path)
    dataset = tmp_path / "dataset.parquet"
    for text, needle in (("{", "not JSON"), ('{"format": "other/1", "files": {}}', "format 'other/1'"),
                         (json.dumps({"format": OUTPUT_MANIFEST_FORMAT, "files": {"../x": {"sha256": "0" * 64,
                                                                                          "size": 1}}}), "malformed")):
        (folder / OUTPUT_MANIFEST_NAME).write_text(text)
        status, err = _run_dataset(capsys, params_path, folder, dataset)
        _assert_refused(status, err, dataset, "manifest.json: ", needle)


def test_shard_not_listed_is_refused(collected, tmp_path, capsys):
    _, params_path, _, out = collected
    folder = _copy(out, tmp_path)
    shutil.copy(folder / shard_name(0), folder / shard_name(2))
    dataset = tmp_path / "dataset.parquet"
    status, err = _run_dataset(capsys, params_path, folder, dataset)
    _assert_refused(status, err, dataset, "shard-00002.mcap: a shard not listed in manifest.json")


def test_listed_shard_missing_is_refused(collected, tmp_path, capsys):
    _, params_path, _, out = collected
    folder = _copy(out, tmp_path)
    (folder / shard_name(1)).unlink()
    dataset = tmp_path / "dataset.parquet"
    status, err = _run_dataset(capsys, params_path, folder, dataset)
    _assert_refused(status, err, dataset, "shard-00001.mcap: listed in manifest.json but missing")


# ----------------------------------------------------------------------------- collect's output folder


def test_foreign_partial_in_the_output_folder_is_refused_before_simulating(tmp_path):
    out = tmp_path / "rollouts"
    out.mkdir()
    (out / "x.partial").write_text("someone else's")
    (tmp_path / "calls").mkdir()
    recording = functools.partial(_recording_rollout, marker_dir=str(tmp_path / "calls"))
    with pytest.raises(CollectionError, match=r"x.partial: not an output of collect; move it away \(nothing was "
                                              r"changed\)"):
        collect(_params(), out, work_root=tmp_path / "work", rollout_fn=recording, **QUIET)
    assert not list((tmp_path / "calls").iterdir()), "a rollout was simulated before the folder was refused"
    assert not list(tmp_path.glob("work/*/shard-*.mcap"))
    assert sorted(p.name for p in out.iterdir()) == ["x.partial"]


def test_an_earlier_output_with_its_manifest_is_replaced(collected, tmp_path):
    params, _, root, out = collected
    folder = _copy(out, tmp_path)
    (tmp_path / "calls").mkdir()
    recording = functools.partial(_recording_rollout, marker_dir=str(tmp_path / "calls"))
    _, run = collect(params, folder, work_root=root / "work", rollout_fn=recording, **QUIET)
    assert run.shards_simulated == 0 and not list((tmp_path / "calls").iterdir())
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == {p.name: p.read_bytes() for p in out.iterdir()}


@pytest.mark.parametrize("kind", ["FIFO", "regular file"])
def test_dataset_names_a_rollouts_path_that_is_not_a_folder(tmp_path, kind):
    from quad.study.dataset import RolloutsFolderError, build_dataset

    path = tmp_path / "rollouts"
    if kind == "FIFO":
        os.mkfifo(path)
    else:
        path.write_text("x\n")
    with pytest.raises(RolloutsFolderError, match=rf"rollouts: an? {kind}, not a rollouts folder"):
        build_dataset(None, path)
