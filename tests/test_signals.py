"""Signals to a stage script, in a loop at random moments: SIGINT exits 130, SIGTERM 143, one
"interrupted" line and never a traceback; no lock is left, and a rerun gives the uninterrupted index."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tiny_config import REPO, write_tiny

STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}
MOMENTS = ("start", "simulation", "end")
RUNS = 6
"""Interrupted runs (each followed by a rerun), the moments and signals taken in turn."""
SHARDS = 6
FIELDS = {"shard_size": 2, "duration_s": 1.0}
"""12 rollouts of 1 s in 6 shards: a simulation of a second or two, long enough to be hit."""


def _stage(tmp: Path) -> subprocess.Popen:
    """The collect stage script on tmp/params.yaml, in its own session."""
    env = {**os.environ, "DVC_NO_ANALYTICS": "1"}
    return subprocess.Popen([sys.executable, str(REPO / "stages/collect.py"), str(tmp / "params.yaml"),
                             str(tmp / "rollouts"), str(tmp / "work"), str(tmp / "collect.json"),
                             str(tmp / "collect_run.json")], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _handles_sigterm(pid: int) -> bool:
    """Whether the process has a handler of its own for SIGTERM (run_stage's, once it runs)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next(int(ln.split()[1], 16) for ln in status.splitlines() if ln.startswith("SigCgt:"))
    return bool(caught >> (signal.SIGTERM - 1) & 1)


def _shards(tmp: Path) -> int:
    return len(list(tmp.glob("work/*/shard-*.mcap")))


def _wait_until(ready, proc: subprocess.Popen, timeout_s: float = 120.0) -> bool:
    """Poll ready() until true; False if the process ended first."""
    deadline = time.monotonic() + timeout_s
    while not ready():
        if proc.poll() is not None:
            return False
        assert time.monotonic() < deadline, "the stage never got there"
        time.sleep(0.01)
    return True


def _reach(moment: str, tmp: Path, proc: subprocess.Popen, rng: random.Random) -> bool:
    """Wait for the moment: start (handlers installed, nothing simulated), simulation (a shard
    finished), end (all shards finished: index, assembly, teardown left); then a random pause."""
    if not _wait_until(lambda: _handles_sigterm(proc.pid), proc):
        return False
    if moment == "start":
        time.sleep(rng.uniform(0.0, 0.8))
    elif moment == "simulation":
        reached = _wait_until(lambda: _shards(tmp) >= 1, proc)
        time.sleep(rng.uniform(0.0, 0.1))
        return reached
    else:
        reached = _wait_until(lambda: _shards(tmp) >= SHARDS, proc)
        time.sleep(rng.uniform(0.0, 0.05))
        return reached
    return True


def _index(tmp: Path) -> bytes:
    return (tmp / "rollouts" / "index.parquet").read_bytes()


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> bytes:
    """The index bytes of an uninterrupted run."""
    tmp = tmp_path_factory.mktemp("reference")
    write_tiny(tmp / "params.yaml", **FIELDS)
    proc = _stage(tmp)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    return _index(tmp)


def _check_interrupted(proc: subprocess.Popen, sig: signal.Signals, err: str, tmp: Path, moment: str) -> bool:
    """rc 130/143, one interrupted line, no traceback, no lock or partial file left. False: the run
    had finished when the signal came (possible at the end only)."""
    done = proc.returncode == 0 and "collect: done" in err and "interrupted" not in err
    what = f"{moment} {sig.name}: rc {proc.returncode}\n{err}"
    assert not done or moment == "end", what
    if not done:
        assert proc.returncode == STATUS[sig], what
        lines = [ln for ln in err.splitlines() if "interrupted" in ln]
        expected = "collect: interrupted (SIGTERM)" if sig == signal.SIGTERM else "collect: interrupted"
        assert lines == [expected], what
    assert "Traceback" not in err and "Exception ignored" not in err, what
    left = [*tmp.rglob("*.lock"), *tmp.glob("work/**/*.partial"), *tmp.glob("rollouts/*.partial")]
    assert not left, left          # (collect's out-dir swap, rollouts.<pid>.partial beside it, is not checked)
    return not done


def test_signals_at_random_moments(tmp_path, reference):
    rng = random.Random(os.environ.get("QUAD_SIGNAL_SEED", "signals"))
    cases = [(MOMENTS[k % len(MOMENTS)], (signal.SIGINT, signal.SIGTERM)[k % 2]) for k in range(RUNS)]
    interrupted = 0
    for k, (moment, sig) in enumerate(cases):
        tmp = tmp_path / f"run{k}"
        tmp.mkdir()
        write_tiny(tmp / "params.yaml", **FIELDS)
        proc = _stage(tmp)
        if _reach(moment, tmp, proc, rng):
            if sig == signal.SIGINT or k % 4 == 1:      # Ctrl-C: the whole group; SIGTERM: alternately
                os.killpg(proc.pid, sig)
            else:
                os.kill(proc.pid, sig)
        _, err = proc.communicate(timeout=120)
        interrupted += _check_interrupted(proc, sig, err, tmp, moment)
        rerun = _stage(tmp)
        _, err2 = rerun.communicate(timeout=300)
        assert rerun.returncode == 0, f"{moment} {sig.name}: {err}\n---\n{err2}"
        assert _index(tmp) == reference, f"{moment} {sig.name}"
    assert interrupted >= RUNS - RUNS // len(MOMENTS), "the end came too late in every try"
    print(f"{interrupted}/{RUNS} runs interrupted")


def _holds_or_handles_sigterm(pid: int) -> bool:
    """Whether the process blocks SIGTERM (quad.cli_entry, while modules load) or handles it."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    fields = {ln.split(":")[0]: ln.split()[1] for ln in status.splitlines() if ln.startswith(("SigBlk:", "SigCgt:"))}
    return any(int(v, 16) >> (signal.SIGTERM - 1) & 1 for v in fields.values())


CLI_RUNS = 12


def test_quad_sim_signals_at_random_moments(tmp_path):
    """`quad sim --mcap` (the console script) interrupted anywhere from start-up to the log's write: 130
    or 143, one interrupted line, no traceback or ignored exception, and no log or partial file left.
    (The quad package's own import, some 0.1 s before quad.cli_entry's first line, is Python's.)"""
    quad = Path(sys.executable).parent / "quad"
    rng = random.Random(7)
    for k in range(CLI_RUNS):
        sig = (signal.SIGINT, signal.SIGTERM)[k % 2]
        log = tmp_path / f"run{k}.mcap"
        proc = subprocess.Popen([str(quad), "sim", "--vx", "0.3", "--vy", "0", "--duration", "60", "--mcap", str(log)],
                                cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        pid = proc.pid
        assert _wait_until(lambda: _holds_or_handles_sigterm(pid), proc, timeout_s=30.0)   # noqa: B023
        time.sleep(rng.uniform(0.0, 1.5))
        proc.send_signal(sig)
        err = proc.communicate(timeout=60)[1]
        what = f"run {k} {sig.name}: rc {proc.returncode}\n{err}"
        assert proc.returncode == STATUS[sig], what
        lines = [ln for ln in err.splitlines() if "interrupted" in ln]
        assert lines == ["quad sim: interrupted" + (" (SIGTERM)" if sig == signal.SIGTERM else "")], what
        assert "Traceback" not in err and "Exception ignored" not in err, what
        assert not list(tmp_path.glob(f"run{k}.mcap*")), what


SWALLOWING_STAGE = """
import os, signal, sys, time
from quad.stage import run_stage

class Slow:
    def __del__(self):                      # the signal lands here: Python swallows what it raises
        os.kill(os.getpid(), signal.SIG)
        time.sleep(0.2)

def main():
    for _ in range(50):                     # 10 s if the interrupt were lost
        Slow()
        time.sleep(0.2)
    print("ran to the end", file=sys.stderr)

sys.exit(run_stage("demo", main, "python demo.py"))
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_swallowed_in_a_destructor_still_ends_the_stage(sig):
    """A KeyboardInterrupt raised inside __del__ is lost ("Exception ignored in ..."); the stage's
    unraisable hook sends the signal again, so the stage still ends at once with 130/143 and one line."""
    code = SWALLOWING_STAGE.replace("signal.SIG)", f"signal.{sig.name})")
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert done.returncode == STATUS[sig], done.stderr
    assert time.monotonic() - start < 8.0
    assert "ran to the end" not in done.stderr and "Exception ignored" not in done.stderr, done.stderr
    assert [ln for ln in done.stderr.splitlines() if "interrupted" in ln] == [
        "demo: interrupted" + (" (SIGTERM)" if sig == signal.SIGTERM else "")], done.stderr
