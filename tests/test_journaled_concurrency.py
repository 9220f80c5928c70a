"""Two concurrent runs of a journaled tuning stage in one checkout: the second is refused at once in
one line naming the first, and the first, held mid-run by a signal while the second tries, finishes
with the same bytes as a run alone."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import yaml
from tiny_config import REPO, tiny_raw

from quad.columns import Q_COLUMNS

# stage: (the tuning function the first run stops in, the stage's arguments; OUT_* are its outputs)
STAGES = {
    "robust_offset": ("quad.study.robust_offset:tune_offset", ["params.yaml", "robust_q.parquet", "OUT_q.parquet",
                                                              "OUT_m.json"]),
    "adaptive_tune": ("quad.study.adaptive_offsets:tune_offsets", ["params.yaml", "robust_q.parquet", "model.npz",
                                                                  "OUT_q.parquet", "OUT_m.json"]),
}

# Runs a stage script as __main__ with the named tuning function wrapped to stop the process
# (SIGSTOP) as it starts: by then the work folder is locked and the params are read.
HELD = """
import importlib, os, runpy, signal, sys
module_name, function = sys.argv[1].split(":")
module = importlib.import_module(module_name)
real = getattr(module, function)
def held(*args, **kwargs):
    os.kill(os.getpid(), signal.SIGSTOP)
    return real(*args, **kwargs)
setattr(module, function, held)
sys.argv = sys.argv[2:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def _inputs(folder: Path) -> None:
    """Tiny params (one command, one generation of four, adaptive_tune at one level) and a robust Q
    table of six nodes."""
    folder.mkdir(parents=True)
    raw = tiny_raw()
    raw["robust"]["offset"].update(generations=1)
    raw["adaptive"]["tune"].update(generations=1, loads_kg=[5.0])
    (folder / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    rows = [{"node_vx": vx, "node_vy": vy, "ix": i, "iy": j, "pred_p_fall": 0.01}
            for i, vx in enumerate((-0.5, 0.0, 0.5)) for j, vy in enumerate((-0.3, 0.3))]
    q = np.random.default_rng(3).uniform(0.5, 50.0, size=(len(rows), 12))
    table = pl.DataFrame(rows).with_columns(*(pl.Series(c, q[:, k]) for k, c in enumerate(Q_COLUMNS)))
    table.write_parquet(folder / "robust_q.parquet")


def _outputs(folder: Path, args: list[str]) -> dict[str, bytes]:
    return {a: (folder / a).read_bytes() for a in args if a.startswith("OUT_")}


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_a_second_run_is_refused_and_the_first_finishes_with_the_bytes_of_a_run_alone(tmp_path, stage):
    target, args = STAGES[stage]
    script = str(REPO / f"stages/{stage}.py")
    alone, shared = tmp_path / "alone", tmp_path / "shared"
    _inputs(alone)
    _inputs(shared)
    done = subprocess.run([sys.executable, script, *args], cwd=alone, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr

    first = subprocess.Popen([sys.executable, "-c", HELD, target, script, *args], cwd=shared,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _, status = os.waitpid(first.pid, os.WUNTRACED)           # stopped inside the tuning, lock held
        assert os.WIFSTOPPED(status), first.stderr.read()
        second = subprocess.run([sys.executable, script, *args], cwd=shared, capture_output=True, text=True,
                                timeout=120)
        assert second.returncode == 2 and "Traceback" not in second.stderr, second.stderr
        line, = second.stderr.strip().splitlines()
        assert f"in use by another {stage} run (pid {first.pid} on " in line
        assert not any((shared / a).exists() for a in args if a.startswith("OUT_"))
        os.kill(first.pid, signal.SIGCONT)
        _, err = first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert first.returncode == 0, err
    assert _outputs(shared, args) == _outputs(alone, args)
    assert not (shared / "data" / f".{stage}-work").exists()                  # the first removed its folder
