"""The package map holds (docs/architecture.md): oracles only in tests, shared names in their owners'
modules, small modules and folders."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "quad"
MAX_LINES = 400
MAX_MODULES_PER_FOLDER = 16


def _imports_from(path: Path) -> list[tuple[str, str]]:
    """(module, name) of every ``from quad... import name`` in a file (lazy imports included)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("quad"):
            out += [(node.module, a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(a.name, "") for a in node.names if a.name.startswith("quad")]
    return out


def test_no_production_module_imports_the_test_oracles():
    package = PACKAGE
    offenders = [f"{p.relative_to(package)}: {m}" for p in package.rglob("*.py") if "reference" not in p.parts
                 for m, _ in _imports_from(p) if m == "quad.reference" or m.startswith("quad.reference.")]
    assert not offenders, offenders


def test_no_module_takes_a_constant_from_a_stage_module():
    """Shared names (columns, file names, formats) live in the module that owns them, never in a
    stage's module: only the validate stage's own report module reads the validate module's tables."""
    package = PACKAGE
    stage_modules = {f"quad.study.{p.stem}" for p in (package / "study").glob("*.py")} | {
        f"quad.methods.{name}" for name in ("baselines", "refine_rollouts", "profiles", "robustness")}
    offenders = [f"{p.relative_to(package)}: {name} from {m}" for p in package.rglob("*.py")
                 if p.name != "validate_report.py"
                 for m, name in _imports_from(p) if m in stage_modules and name.isupper()]
    assert not offenders, offenders


def test_no_module_is_over_400_lines_and_no_folder_holds_more_than_16_modules():
    long = [f"{p.relative_to(PACKAGE)}: {n}" for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_LINES]
    assert not long, long
    crowded = {str(d.relative_to(PACKAGE)): n for d in [PACKAGE, *PACKAGE.rglob("*")] if d.is_dir()
               and (n := len([p for p in d.glob("*.py") if p.name != "__init__.py"])) > MAX_MODULES_PER_FOLDER}
    assert not crowded, crowded
