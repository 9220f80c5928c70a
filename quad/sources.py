"""A hash of some of the package's source files, and the source lists of the collect stage (declared once)."""

from __future__ import annotations

import hashlib
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent


def source_digest(rel_paths: tuple[str, ...], *, package: Path = PACKAGE, suffixes: tuple[str, ...] = (".py",)) -> str:
    """sha256 (16 hex digits) over the files at ``rel_paths`` (relative to the package; a folder
    means every file in it with one of ``suffixes``, recursively), names and contents, sorted."""
    digest = hashlib.sha256()
    for rel in rel_paths:
        path = package / rel
        files = sorted(f for f in path.rglob("*") if f.suffix in suffixes) if path.is_dir() else [path]
        for f in files:
            digest.update(f.relative_to(package).as_posix().encode() + b"\0" + f.read_bytes())
    return digest.hexdigest()[:16]


# What a collected rollout's content depends on (paths relative to the quad package; a folder
# means every .py/.xml file in it): the config of what a rollout is, the robot, the controller,
# the simulation, the controller's side of the sensor boundary and the MCAP format. Its hash keys the
# folders that keep simulated shards (quad.store.rollout_jobs.work_fingerprint).
ROLLOUT_SOURCES = ("config/fields.py", "config/controller.py", "config/sensing.py", "config/load.py",
                   "config/yaml_strict.py", "robot", "control", "sim", "estimation", "recording/mcap_log.py",
                   "recording/robot_meta.py", "recording/schema.py", "store/rollout_jobs.py", "columns.py",
                   "float_paths.py")
# What the collect stage runs besides: the sampling, the executors and the shard driver. These do
# not change a rollout of a given job; they decide which jobs there are and how they are stored.
COLLECT_DRIVER_SOURCES = ("__init__.py", "sources.py", "sampling.py", "parallel.py", "store/io.py",
                          "store/lock.py", "store/shards.py", "study/collect.py", "stage.py")
ROBOT_FILES_DEP = "${robot.files_dir}"
"""dvc.yaml's dependency on the robot's files (quad.robot.files), after quad/robot in every stage that
lists it: the folder params.yaml names, which check_params has seen holds the MJCF and all it reads."""


def _with_robot_files(deps: tuple[str, ...]) -> tuple[str, ...]:
    at = deps.index("quad/robot") + 1
    return (*deps[:at], ROBOT_FILES_DEP, *deps[at:])


# dvc.yaml's collect deps, exactly (tests/test_store.py checks it): the stage script and both lists.
COLLECT_DEPS = _with_robot_files(("stages/collect.py",
                                  *(f"quad/{p}" for p in (*ROLLOUT_SOURCES, *COLLECT_DRIVER_SOURCES))))
# dvc.yaml's robust_collect deps, exactly: collect's, its own script, and the distribution's section.
ROBUST_COLLECT_DEPS = _with_robot_files(("stages/robust_collect.py",
                                         *(f"quad/{p}" for p in (*ROLLOUT_SOURCES, *COLLECT_DRIVER_SOURCES,
                                                                 "config/robust.py"))))
PARAMS_STAMP = "data/params_checked.txt"
"""The check_params stage's output: the first dependency of every other stage in dvc.yaml."""
