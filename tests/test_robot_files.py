"""A robot's files as an input (quad.robot.files): what an MJCF makes MuJoCo read is found (includes,
recursively, and every asset kind), bounded before it is read, hashed into one digest, and checked
to lie under robot.files_dir; an edit of any of them changes the rollouts' fingerprint."""

from __future__ import annotations

import dataclasses
import os
import struct
from pathlib import Path

import mujoco
import numpy as np
import pytest
from robot_variants import split_with_include

from quad.robot.files import (
    MJCF_MAX_BYTES,
    RobotFilesError,
    check_files_dir,
    robot_files,
)
from quad.robot.mjcf import load_robot

TETRAHEDRON_OBJ = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


def _hfield_bin(rows: int = 3, cols: int = 4) -> bytes:
    """MuJoCo's custom height-field format: int32 nrow, int32 ncol, float32 data (row-major)."""
    return struct.pack("<ii", rows, cols) + np.linspace(0.0, 1.0, rows * cols, dtype="<f4").tobytes()


def test_an_include_is_found_hashed_and_compiles_as_the_single_file(tmp_path):
    main, included = split_with_include(tmp_path)
    files = robot_files(main)
    assert [(f.ref, f.kind) for f in files.files] == [("", "mjcf"), ("parts/actuators.xml", "mjcf")]
    assert load_robot(str(main)).model.nu == load_robot("go2").model.nu == 12
    before = files.digest
    copy_main, _ = split_with_include(tmp_path / "elsewhere")
    assert robot_files(copy_main).digest == before            # the same files in another folder
    included.write_text(included.read_text().replace("<motor", "<motor ", 1))
    assert robot_files(main).digest != before


def test_a_nested_include_resolves_against_the_main_folder_first_as_mujoco_does(tmp_path):
    """parts/a.xml includes "parts/b.xml" (relative to the main file's folder, as MuJoCo resolves it)."""
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "b.xml").write_text('<mujoco><worldbody><geom name="b" type="sphere" size="0.1"/>'
                                              '</worldbody></mujoco>')
    (tmp_path / "parts" / "a.xml").write_text('<mujoco><include file="parts/b.xml"/></mujoco>')
    main = tmp_path / "main.xml"
    main.write_text('<mujoco><include file="parts/a.xml"/></mujoco>')
    found = robot_files(main)
    assert [f.path for f in found.files] == [main, tmp_path / "parts/a.xml", tmp_path / "parts/b.xml"]
    assert mujoco.MjModel.from_xml_path(str(main)).geom("b").size[0] == pytest.approx(0.1)


@pytest.mark.parametrize("layout", ["meshdir", "assetdir", "none"])
def test_meshes_and_height_fields_are_found_where_mujoco_reads_them(tmp_path, layout):
    """The file attribute of a mesh and an hfield, under compiler/@meshdir, @assetdir or the main
    folder: found at the path MuJoCo compiles from (the model compiles with only those files there)."""
    folder = {"meshdir": "meshes", "assetdir": "assets", "none": ""}[layout]
    (tmp_path / folder).mkdir(exist_ok=True)
    (tmp_path / folder / "tet.obj").write_text(TETRAHEDRON_OBJ)
    (tmp_path / folder / "ground.bin").write_bytes(_hfield_bin())
    compiler = f'<compiler {layout}="{folder}"/>' if folder else ""
    main = tmp_path / "robot.xml"
    main.write_text(f'<mujoco>{compiler}<asset><mesh name="tet" file="tet.obj"/>'
                    '<hfield name="ground" file="ground.bin" size="1 1 0.1 0.1"/></asset>'
                    '<worldbody><geom type="hfield" hfield="ground"/><body><freejoint/>'
                    '<geom type="mesh" mesh="tet"/></body></worldbody></mujoco>')
    mujoco.MjModel.from_xml_path(str(main))                   # MuJoCo reads them from there
    found = robot_files(main)
    assert [(f.kind, f.path) for f in found.files[1:]] == [("mesh", tmp_path / folder / "tet.obj"),
                                                           ("hfield", tmp_path / folder / "ground.bin")]
    before = found.digest
    (tmp_path / folder / "ground.bin").write_bytes(_hfield_bin(4, 3))
    assert robot_files(main).digest != before


def test_texture_files_and_a_cube_texture_faces_are_found_under_texturedir(tmp_path):
    (tmp_path / "tex").mkdir()
    for name in ("skin.png", "r.png", "l.png"):
        (tmp_path / "tex" / name).write_bytes(b"not decoded here")
    main = tmp_path / "robot.xml"
    main.write_text('<mujoco><compiler texturedir="tex" meshdir="m"/><asset>'
                    '<texture name="a" type="2d" file="skin.png"/>'
                    '<texture name="c" type="cube" fileright="r.png" fileleft="l.png"/></asset></mujoco>')
    found = robot_files(main)
    assert [(f.ref, f.kind) for f in found.files[1:]] == [("skin.png", "texture"), ("r.png", "texture"),
                                                          ("l.png", "texture")]
    assert all(f.path.parent == tmp_path / "tex" for f in found.files[1:])


def _one_line(exc: pytest.ExceptionInfo, *parts: str) -> str:
    text = str(exc.value)
    assert "\n" not in text and text.startswith("robot.model: "), text
    for part in parts:
        assert part in text, text
    return text


def test_an_include_of_a_fifo_is_refused_without_opening_it(tmp_path):
    fifo = tmp_path / "legs.xml"
    os.mkfifo(fifo)
    main = tmp_path / "robot.xml"
    main.write_text('<mujoco><include file="legs.xml"/></mujoco>')
    with pytest.raises(RobotFilesError) as info:              # a FIFO opened would block here: it is not
        robot_files(main)
    _one_line(info, str(fifo), "FIFO", "named 'legs.xml'")


def test_a_huge_sparse_include_is_refused_by_its_size_before_it_is_read(tmp_path):
    big = tmp_path / "big.xml"
    with open(big, "wb") as f:
        f.truncate(MJCF_MAX_BYTES + 1)                        # sparse: no disk, but st_size over the bound
    main = tmp_path / "robot.xml"
    main.write_text('<mujoco><include file="big.xml"/></mujoco>')
    with pytest.raises(RobotFilesError) as info:
        robot_files(main)
    _one_line(info, str(big), "too large")


def test_a_missing_mesh_a_loop_and_bad_xml_are_one_line_each(tmp_path):
    main = tmp_path / "robot.xml"
    main.write_text('<mujoco><asset><mesh name="m" file="gone.stl"/></asset></mujoco>')
    with pytest.raises(RobotFilesError) as info:
        robot_files(main)
    _one_line(info, "gone.stl", "mesh file of the robot")
    (tmp_path / "a.xml").write_text('<mujoco><include file="b.xml"/></mujoco>')
    (tmp_path / "b.xml").write_text('<mujoco><include file="a.xml"/></mujoco>')
    main.write_text('<mujoco><include file="a.xml"/></mujoco>')
    with pytest.raises(RobotFilesError) as info:
        robot_files(main)
    _one_line(info, "includes itself")
    (tmp_path / "b.xml").write_text("<mujoco><worldbody>")
    with pytest.raises(RobotFilesError) as info:
        robot_files(main)
    _one_line(info, "b.xml", "not XML")


def test_files_dir_must_hold_every_file_of_a_users_robot(tmp_path):
    main, _ = split_with_include(tmp_path / "robot")
    files = robot_files(main)
    check_files_dir(files, str(tmp_path / "robot"), packaged=False)
    with pytest.raises(RobotFilesError, match=r"^robot.files_dir: '.*/robot/parts' does not hold .*/robot/go2.xml "
                                              r"\(a mjcf file of robot.model\)"):
        check_files_dir(files, str(tmp_path / "robot" / "parts"), packaged=False)
    with pytest.raises(RobotFilesError, match=r"^robot.files_dir: '.*nowhere' is not a folder"):
        check_files_dir(files, str(tmp_path / "nowhere"), packaged=False)
    check_files_dir(robot_files(load_robot("go2").source), "quad/robot/", packaged=True)
    with pytest.raises(RobotFilesError, match=r"^robot.files_dir: 'robot' for a packaged robot; it is 'quad/robot'"):
        check_files_dir(robot_files(load_robot("go2").source), "robot", packaged=True)


def test_the_rollout_fingerprint_follows_an_included_file_and_not_the_folder(params, tmp_path):
    from quad.store.rollout_jobs import rollout_fingerprint

    main, included = split_with_include(tmp_path / "a")
    on_file = dataclasses.replace(params, robot=dataclasses.replace(params.robot, model=str(main)))
    load_robot.cache_clear()
    before = rollout_fingerprint(on_file)
    moved = dataclasses.replace(on_file, robot=dataclasses.replace(on_file.robot, files_dir="elsewhere"))
    assert rollout_fingerprint(moved) == before               # where DVC looks is not what a rollout is
    included.write_text(included.read_text().replace("<motor", "<motor ", 1))
    load_robot.cache_clear()
    assert rollout_fingerprint(on_file) != before
    load_robot.cache_clear()


def _on_file(main: Path, **collect):
    from tiny_config import tiny_raw

    from quad.config import params_from_dict

    raw = tiny_raw(rollouts=4, shard_size=4, **collect)
    raw["robot"].update(model=str(main), files_dir=str(main.parent))
    return params_from_dict(raw)


def test_a_shard_of_another_robot_is_refused_after_an_edit_of_an_included_file(tmp_path):
    """collect on a user's MJCF; the file it includes edited (a motor attribute): the kept shard is of
    another robot, so a run on the same folder stops naming it, and nothing is changed."""
    from quad.study.collect import CollectionError, collect, shard_name

    main, included = split_with_include(tmp_path / "robot")
    out = tmp_path / "rollouts"
    load_robot.cache_clear()
    collect(_on_file(main), out, log=lambda line: None)
    before = (out / shard_name(0)).read_bytes()
    included.write_text(included.read_text().replace("<motor", "<motor ", 1))
    load_robot.cache_clear()
    with pytest.raises(CollectionError, match=r"shard-00000.mcap: simulated under other parameters or robot files"):
        collect(_on_file(main), out, log=lambda line: None)
    assert (out / shard_name(0)).read_bytes() == before
    load_robot.cache_clear()


def test_quad_view_warns_when_the_robot_at_the_logged_path_has_changed(params, tmp_path):
    from quad.recording.robot_meta import logged_robot, robot_record

    main, included = split_with_include(tmp_path / "robot")
    load_robot.cache_clear()
    meta = robot_record(dataclasses.replace(params.robot, model=str(main)))
    assert meta["robot_files_sha256"] == robot_files(main).digest
    said: list[str] = []
    assert logged_robot(meta, warn=said.append)[0] == str(main) and said == []
    included.write_text(included.read_text().replace("<motor", "<motor ", 1))
    load_robot.cache_clear()
    assert logged_robot(meta, warn=said.append)[0] == str(main)
    assert len(said) == 1 and said[0].startswith(f"warning: robot '{main}': its files differ from those the log "
                                                 "was simulated with")
    load_robot.cache_clear()


@pytest.mark.slow
def test_dvc_sees_an_edit_of_a_users_mjcf_and_of_the_file_it_includes(tmp_path):
    """In a tiny copy of the repo on a user's two-file robot (robot/go2.xml including
    robot/parts/actuators.xml, robot.files_dir: robot): after `dvc repro`, an edit of the included
    file makes `dvc status` report the simulating stage and `dvc repro` rerun it; so does an edit of
    the main file."""
    import subprocess

    import yaml
    from test_pipeline_e2e import _ran
    from tiny_config import copy_tiny_repo, run_dvc

    repo = copy_tiny_repo(tmp_path / "repo", stages=("controller_report",))
    main, included = split_with_include(repo / "robot")
    raw = yaml.safe_load((repo / "params.yaml").read_text())
    raw["robot"].update(model="robot/go2.xml", files_dir="robot")
    (repo / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    subprocess.run(["git", "add", "-A"], cwd=repo, check=True)
    assert _ran(run_dvc(repo, "repro").stdout) == ["check_params", "controller_report"]
    assert "Data and pipelines are up to date" in run_dvc(repo, "status").stdout
    for edited in (included, main):
        edited.write_text(edited.read_text().replace("<motor", "<motor ", 1) if edited == included
                          else edited.read_text() + "\n<!-- edited -->\n")
        status = run_dvc(repo, "status").stdout
        assert "controller_report:" in status and "modified:" in status and "robot" in status, status
        assert _ran(run_dvc(repo, "repro").stdout) == ["check_params", "controller_report"]
        assert "Data and pipelines are up to date" in run_dvc(repo, "status").stdout


def test_check_params_refuses_a_files_dir_that_misses_a_file_in_one_line(tmp_path):
    import subprocess
    import sys

    import yaml
    from tiny_config import REPO, write_tiny

    main, _ = split_with_include(tmp_path / "robot")
    params_path = write_tiny(tmp_path / "params.yaml")
    raw = yaml.safe_load(params_path.read_text())
    raw["robot"].update(model=str(main), files_dir=str(tmp_path / "robot" / "parts"))
    params_path.write_text(yaml.safe_dump(raw, sort_keys=False))
    stamp = tmp_path / "stamp.txt"
    done = subprocess.run([sys.executable, str(REPO / "stages/check_params.py"), str(params_path), str(stamp)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 2 and not stamp.exists(), done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "robot.files_dir: " in lines[0] and "does not hold" in lines[0], done.stderr
