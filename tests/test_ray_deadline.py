"""collect on a Ray address that does not answer: one line naming it and exit 2 past
collect.ray_connect_timeout_s, SIGTERM while connecting gives 143; locks released either way."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from tiny_config import REPO, write_tiny

pytest.importorskip("ray")

TIMEOUT_S = 2.0
RAY_ABORT = "Tried to complete task that was not pending"
"""Ray 2.60's driver check that fails, rarely, when a task's reply arrives as the run is interrupted."""
START_UP_S = 15.0
"""Generous bound on the stage's start (imports of quad, polars, ray) on two busy cores."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def _silent_server() -> Iterator[str]:
    """A TCP port that accepts connections and never says a word (not a Ray GCS): HOST:PORT."""
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(16)
        yield f"127.0.0.1:{server.getsockname()[1]}"


def _start(tmp_path: Path, address: str, timeout_s: float) -> tuple[subprocess.Popen, Path]:
    """The collect stage script on executor ray at address; its stderr goes to a file (returned)."""
    params = write_tiny(tmp_path / "params.yaml", shard_size=2, executor="ray", ray_address=address,
                        ray_connect_timeout_s=timeout_s)
    out = tmp_path / "rollouts"
    err = tmp_path / "stderr.txt"
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_ADDRESS": ""}
    with open(err, "w") as f:
        proc = subprocess.Popen([sys.executable, str(REPO / "stages/collect.py"), str(params), str(out),
                                 str(tmp_path / "work"), str(tmp_path / "collect.json"),
                                 str(tmp_path / "collect_run.json")], env=env, stdout=subprocess.DEVNULL,
                                stderr=f, start_new_session=True)
    return proc, err


def _wait(proc: subprocess.Popen, timeout_s: float) -> int:
    """The exit status; the process group killed (and the test failed) if it runs past timeout_s."""
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        pytest.fail(f"still running after {timeout_s} s")


def _wait_for_line(err: Path, text: str, proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in err.read_text():
        assert proc.poll() is None, err.read_text()
        assert time.monotonic() < deadline, f"no {text!r} line"
        time.sleep(0.05)


def _no_locks(tmp_path: Path) -> None:
    assert not list(tmp_path.rglob("*.lock")), sorted(tmp_path.rglob("*.lock"))


def _check_one_error_line(err: Path, address: str) -> None:
    text = err.read_text()
    assert "Traceback" not in text, text
    lines = [ln for ln in text.splitlines() if ln.startswith("collect: ray address")]
    assert len(lines) == 1 and address in lines[0] and f"{TIMEOUT_S:g} s" in lines[0], text


@pytest.mark.parametrize("kind", ["refused", "silent"])
def test_unreachable_address_exits_2_after_the_timeout(tmp_path, kind):
    """refused: nothing listens (the TCP probe gives up); silent: a port that is no Ray (ray.init's
    thread is given up on)."""
    with contextlib.ExitStack() as stack:
        address = f"127.0.0.1:{_free_port()}" if kind == "refused" else stack.enter_context(_silent_server())
        start = time.monotonic()
        proc, err = _start(tmp_path, address, TIMEOUT_S)
        rc = _wait(proc, START_UP_S + TIMEOUT_S + 10)
        elapsed = time.monotonic() - start
    assert rc == 2, err.read_text()
    assert TIMEOUT_S <= elapsed < START_UP_S + TIMEOUT_S, elapsed
    _check_one_error_line(err, address)
    _no_locks(tmp_path)


def test_sigterm_while_connecting_exits_143(tmp_path):
    address = f"127.0.0.1:{_free_port()}"
    proc, err = _start(tmp_path, address, 120.0)
    _wait_for_line(err, "on ray", proc)                 # printed just before Ray is joined
    time.sleep(0.5)
    sent = time.monotonic()
    os.kill(proc.pid, signal.SIGTERM)
    rc = _wait(proc, 15.0)
    assert rc == 143, err.read_text()
    assert time.monotonic() - sent < 5.0
    text = err.read_text()
    assert "Traceback" not in text and text.count("interrupted") == 1, text
    _no_locks(tmp_path)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_a_running_ray_collection_and_a_rerun_resumes(tmp_path, sig):
    """A local Ray simulating: the signal ends it within seconds (143 or 130, one interrupted line),
    finished shards are kept, no lock is left, and the same command finishes the rest."""
    write_tiny(tmp_path / "params.yaml", shard_size=2, duration_s=1.0, executor="ray")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_ADDRESS": ""}
    cmd = [sys.executable, str(REPO / "stages/collect.py"), str(tmp_path / "params.yaml"),
           str(tmp_path / "rollouts"), str(tmp_path / "work"), str(tmp_path / "collect.json"),
           str(tmp_path / "collect_run.json")]
    err = tmp_path / "stderr.txt"
    with open(err, "w") as f:
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=f, start_new_session=True)
    _wait_for_line(err, "1/6 shards", proc, timeout_s=120.0)
    sent = time.monotonic()
    (os.killpg if sig == signal.SIGINT else os.kill)(proc.pid, sig)     # Ctrl-C reaches the whole group
    rc = _wait(proc, 30.0)
    if RAY_ABORT in err.read_text():        # Ray 2.60's driver, not quad: a task reply racing the interrupt
        pytest.skip(f"Ray's core worker aborted ({RAY_ABORT!r}): a known Ray race, docs/open-work.md")
    assert rc == (130 if sig == signal.SIGINT else 143), err.read_text()
    assert time.monotonic() - sent < 10.0
    text = err.read_text()
    assert "Traceback" not in text and text.count("interrupted") == 1, text
    _no_locks(tmp_path)
    rerun = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert "shards: 0 kept" not in rerun.stderr and "12 rollouts, 12 ok" in rerun.stderr, rerun.stderr
