"""dvc.yaml cannot drift from the code: every stage depends on the code it imports and, if it
simulates, on every param that changes a rollout.

A stage's code is the closure of the ``quad`` modules its script imports, found statically (every
``import`` in a module, those inside functions included, so lazy imports count), less the
validation code of the config tree (quad/config/__init__.py, study.py, tree.py, robust.py, adaptive.py): the values it
checks are tracked as params, and the check_params stage, which every stage waits for, depends on
it. The params that change a rollout are every leaf of the sections that
quad.store.rollout_jobs.rollout_fingerprint hashes: robot, sim, control, gait, swing, stance and
mpc but the named Q sets (a stage uses those by name), and for collect, whose logs are its
output, the two recording keys of a collection.
"""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest
import yaml

from quad.config.tree import Params
from quad.sources import PARAMS_STAMP, ROBOT_FILES_DEP

REPO = Path(__file__).resolve().parents[1]
PIPELINE = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
ROBOT_FILES_DIR = yaml.safe_load((REPO / "params.yaml").read_text())["robot"]["files_dir"]
ROLLOUT_SECTIONS = ("robot", "sim", "control", "gait", "swing", "stance", "mpc")
NOT_ROLLOUT = {"mpc.q_sets"}
COLLECTION_LOG_PARAMS = {"recording.collection_every_ticks", "recording.foxglove_in_collections"}
ROLLOUT_MODULE = REPO / "quad/sim/rollout.py"
# Modules that only accept or refuse params (check_params, which depends on all of quad/config,
# reruns when they change; no stage's output depends on them).
CONFIG_VALIDATION = {REPO / "quad" / "config" / name
                     for name in ("__init__.py", "study.py", "tree.py", "robust.py", "adaptive.py", "commands.py",
                                  "sensed.py")}
STAMP = PARAMS_STAMP


def module_file(name: str) -> Path | None:
    """quad.a.b -> quad/a/b.py or quad/a/b/__init__.py (None: not a quad module)."""
    if name != "quad" and not name.startswith("quad."):
        return None
    base = REPO.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def imported_modules(path: Path) -> set[str]:
    """Every module name an ``import`` of the file names (absolute imports; ``from a import b`` gives a and a.b)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def code_closure(script: Path) -> set[Path]:
    """The script and every quad source file it imports, transitively (packages' __init__ included)."""
    seen: set[Path] = set()
    todo = [script]
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        for name in imported_modules(path):
            parts = name.split(".")
            for k in range(1, len(parts) + 1):           # importing quad.a.b runs quad/__init__ and quad/a/__init__
                found = module_file(".".join(parts[:k]))
                if found is not None and found not in seen:
                    todo.append(found)
    return seen


def covered(path: Path, deps: list[str]) -> bool:
    rel = path.relative_to(REPO)
    return any(rel == Path(d) or Path(d) in rel.parents for d in deps)


def rollout_params() -> set[str]:
    """Every leaf key of the controller sections of params.yaml (dotted), but the named Q sets."""
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    keys: set[str] = set()

    def walk(prefix: str, value) -> None:
        if isinstance(value, dict) and prefix not in NOT_ROLLOUT:
            for k, v in value.items():
                walk(f"{prefix}.{k}", v)
        elif prefix not in NOT_ROLLOUT:
            keys.add(prefix)

    for section in ROLLOUT_SECTIONS:
        walk(section, raw[section])
    return keys


def declared_params(stage: dict) -> set[str]:
    out: set[str] = set()
    for entry in stage.get("params", []):
        out.update(entry if isinstance(entry, dict) else [entry])
    return out


def depends_on(key: str, declared: set[str]) -> bool:
    """Whether a declared param (a leaf or a whole group, ``mpc``) covers ``key``."""
    parts = key.split(".")
    return any(".".join(parts[:k]) in declared for k in range(1, len(parts) + 1))


def _script(stage: dict) -> Path:
    return REPO / next(w for w in stage["cmd"].split() if w.startswith("stages/"))


def deps_of(stage: dict) -> list[str]:
    """The stage's deps with dvc.yaml's one template (the robot's files) resolved as DVC does."""
    return [ROBOT_FILES_DIR if d == ROBOT_FILES_DEP else d for d in stage["deps"]]


LOADING_ROBOT = tuple(sorted(name for name, stage in PIPELINE.items()
                            if ROLLOUT_MODULE in code_closure(_script(stage))))
"""The stages whose code loads the robot (they import quad.sim.rollout): found from their imports."""
READING_ROLLOUTS = ("dataset", "robust_dataset")
"""Of those, the ones that only read a collection (checking its fingerprint, which hashes the robot's
files): a changed param reaches them through the collection they depend on."""
SIMULATING = tuple(name for name in LOADING_ROBOT if name not in READING_ROLLOUTS)
"""The stages that run closed-loop rollouts."""


def test_the_controller_sections_are_the_rollout_sections():
    names = [f.name for f in dataclasses.fields(Params)]
    assert set(ROLLOUT_SECTIONS) <= set(names)


@pytest.mark.parametrize("name", sorted(PIPELINE))
def test_every_stage_depends_on_the_code_it_imports(name):
    stage = PIPELINE[name]
    missing = sorted(str(p.relative_to(REPO)) for p in code_closure(_script(stage)) - CONFIG_VALIDATION
                     if p.stat().st_size and not covered(p, deps_of(stage)))
    assert not missing, f"{name}: imports {missing} but dvc.yaml does not list them"


def test_the_simulating_stages_are_found():
    assert {"collect", "robust_collect", "validate", "adaptive_tune", "controller_report"} <= set(SIMULATING)


@pytest.mark.parametrize("name", LOADING_ROBOT)
def test_every_stage_that_loads_the_robot_depends_on_its_files(name):
    """An edit of a user's MJCF, or of a file it includes, reruns every stage that simulates it."""
    assert ROBOT_FILES_DEP in PIPELINE[name]["deps"], name


@pytest.mark.parametrize("name", SIMULATING)
def test_every_simulating_stage_depends_on_every_rollout_param(name):
    stage = PIPELINE[name]
    declared = declared_params(stage)
    wanted = rollout_params() | (COLLECTION_LOG_PARAMS if name in ("collect", "robust_collect") else set())
    missing = sorted(k for k in wanted if not depends_on(k, declared))
    assert not missing, f"{name} simulates but does not depend on {missing}"


@pytest.mark.parametrize("name", sorted(set(PIPELINE) - {"check_params"}))
def test_every_stage_waits_for_the_params_check(name):
    assert STAMP in PIPELINE[name]["deps"], name


def test_the_params_check_depends_on_the_whole_params_file():
    assert "params.yaml" in PIPELINE["check_params"]["deps"]
    assert PIPELINE["check_params"]["outs"] == [STAMP]


@pytest.mark.parametrize("name", sorted(PIPELINE))
def test_every_listed_code_dependency_exists(name):
    """A dep on a moved or deleted source file would make `dvc repro` fail (or, as a folder, hash nothing)."""
    missing = [d for d in deps_of(PIPELINE[name]) if not d.startswith("data/") and not (REPO / d).exists()]
    assert not missing, f"{name}: dvc.yaml lists {missing}, which do not exist"


@pytest.mark.parametrize("name", sorted(PIPELINE))
def test_every_path_on_the_command_line_is_a_dependency_or_an_output(name):
    """A file the stage reads but dvc.yaml does not list would go stale without DVC noticing."""
    stage = PIPELINE[name]
    declared = set(stage["deps"])
    for kind in ("outs", "metrics", "plots"):
        declared.update(e if isinstance(e, str) else next(iter(e)) for e in stage.get(kind, []))
    paths = [w for w in stage["cmd"].split() if w.startswith(("data/", "reports/"))]
    undeclared = [w for w in paths if w not in declared and not w.startswith("data/.")]   # data/.x: work folders
    assert not undeclared, f"{name}: its command names {undeclared}, which dvc.yaml neither depends on nor outputs"
