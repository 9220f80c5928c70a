"""The pinned float paths (quad.float_paths): set on import of quad, before numpy, numba and torch."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from quad.float_paths import PINS, SWITCH, can_pin, cpu_flags, pin_float_paths

REPO = Path(__file__).resolve().parents[1]
NUMERIC = ("numpy", "numba", "torch", "scipy", "mujoco", "daqp", "osqp")


def test_pins_fill_what_the_caller_left_unset():
    env = {"ATEN_CPU_CAPABILITY": "default"}
    now = pin_float_paths(env, pinnable=True)
    assert env["ATEN_CPU_CAPABILITY"] == "default"                   # the caller's choice stays
    assert all(env[k] == v for k, v in PINS.items() if k != "ATEN_CPU_CAPABILITY")
    assert now == {k: env[k] for k in PINS}


def test_host_mode_and_an_unpinnable_cpu_set_nothing(capsys):
    env = {SWITCH: "host"}
    assert pin_float_paths(env, pinnable=True) == {} and env == {SWITCH: "host"}
    env = {}
    assert pin_float_paths(env, pinnable=False) == {} and env == {}
    assert "lacks AVX2/FMA: float paths not pinned" in capsys.readouterr().err


def test_an_unknown_mode_is_refused():
    with pytest.raises(ValueError, match="QUAD_FLOAT_PATHS: 'fast', expected 'pinned' or 'host'"):
        pin_float_paths({SWITCH: "fast"}, pinnable=True)


@pytest.mark.parametrize("argv", [["stages/check_params.py", "params.yaml", "stamp.txt"],
                                  ["-m", "quad.cli", "sim", "--vx", "0.1", "--vy", "0"]])
def test_an_unknown_mode_ends_a_stage_or_the_cli_in_one_line_exit_2(tmp_path, argv):
    argv = [str(REPO / a) if a.startswith("stages/") else a for a in argv]
    env = {**os.environ, SWITCH: "fast", "PYTHONPATH": str(REPO)}
    done = subprocess.run([sys.executable, *argv], cwd=REPO if "-m" in argv else tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == "", done.stderr
    assert done.stderr.splitlines() == ["quad: QUAD_FLOAT_PATHS: 'fast', expected 'pinned' or 'host'"]
    assert list(tmp_path.iterdir()) == []


def test_cpu_flags_and_what_can_be_pinned():
    text = "processor\t: 0\nflags\t\t: fpu sse2 avx avx2 fma bmi2\n"
    assert {"avx2", "fma"} <= cpu_flags(text)
    assert can_pin("x86_64", cpu_flags(text))
    assert not can_pin("x86_64", {"sse2", "avx"})                     # no AVX2: the pinned code cannot run
    assert not can_pin("aarch64", cpu_flags(text))


def _libraries_after_import(extra_env: dict[str, str]) -> dict:
    code = ("import json, quad, numpy, numba, torch\n"
            "from numpy._core._multiarray_umath import __cpu_dispatch__\n"
            "print(json.dumps({'torch': torch.backends.cpu.get_cpu_capability(), 'numba': numba.config.CPU_NAME,"
            " 'numba_features': numba.config.CPU_FEATURES, 'numpy_disabled': __import__('os').environ.get("
            "'NPY_DISABLE_CPU_FEATURES')}))")
    env = {k: v for k, v in os.environ.items() if k not in PINS and k != SWITCH}
    env.update(PYTHONPATH=str(REPO), **extra_env)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not can_pin(), reason="this CPU cannot run the pinned code")
def test_importing_quad_pins_numpy_numba_and_torch():
    seen = _libraries_after_import({})
    assert seen == {"torch": "AVX2", "numba": "haswell", "numba_features": "",
                    "numpy_disabled": PINS["NPY_DISABLE_CPU_FEATURES"]}
    user = _libraries_after_import({"ATEN_CPU_CAPABILITY": "default"})
    assert user["torch"] == "DEFAULT" and user["numba"] == "haswell"


@pytest.mark.parametrize("script", sorted((REPO / "stages").glob("*.py")), ids=lambda p: p.name)
def test_every_stage_imports_quad_before_any_numeric_library(script):
    """The pins are environment variables read when each library is imported: a stage that imported
    numpy or torch before quad would run on the host's paths."""
    first_quad = None
    for k, node in enumerate(ast.parse(script.read_text()).body):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                 else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
        for name in names:
            top = name.split(".")[0]
            if top == "quad" and first_quad is None:
                first_quad = k
            if top in NUMERIC:
                assert first_quad is not None and first_quad < k, f"{script.name} imports {name} before quad"
