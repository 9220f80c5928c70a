"""The README's Ray recipe, tested: a local Ray on loopback, and a two-node cluster on 127.0.0.1
(token authentication, as Ray 2.60 needs for a second node) that loses a node mid-run."""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import polars as pl
import psutil
import pytest
from tiny_config import REPO, tiny_raw, write_tiny

from quad.config import params_from_dict
from quad.study.collect import collect

RAY = str(Path(sys.executable).with_name("ray"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _kill_tree(pid: int) -> None:
    """SIGKILL a process and its descendants, by pid."""
    try:
        root = psutil.Process(pid)
    except psutil.NoSuchProcess:
        return
    for p in [*root.children(recursive=True), root]:
        with contextlib.suppress(psutil.NoSuchProcess):
            p.kill()


@pytest.mark.slow
def test_local_ray_starts_no_dashboard(monkeypatch):
    """What the project controls of a local Ray's network face: no dashboard HTTP server. (Ray 2.60
    itself binds its GCS and raylet to all interfaces and rewrites 127.0.0.1: see quad.parallel.)"""
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    from quad.parallel import ExecutorSpec, run_tasks

    listening = []

    def on_done(i, out):                       # in the driver, while Ray is up
        for p in psutil.Process(os.getpid()).children(recursive=True):
            with contextlib.suppress(psutil.Error):
                listening.extend((p.name(), c.laddr.port) for c in p.net_connections(kind="inet")
                                 if c.status == psutil.CONN_LISTEN)

    from quad.sampling import derive_seed

    run_tasks(derive_seed, [1], ExecutorSpec("ray", workers=1), on_done)
    assert listening and not [(n, port) for n, port in listening if port == 8265 or "dashboard" in n.lower()]


@pytest.mark.slow
def test_two_node_cluster_on_loopback_survives_a_lost_node(tmp_path):
    token = secrets.token_hex(32)
    env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": token, "RAY_USAGE_STATS_ENABLED": "0",
           "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           # a lost node is noticed within seconds (the defaults take about half a minute)
           "RAY_health_check_period_ms": "1000", "RAY_health_check_timeout_ms": "1000",
           "RAY_health_check_failure_threshold": "3"}
    port = _free_port()
    address = f"127.0.0.1:{port}"
    common = ["--node-ip-address", "127.0.0.1", "--num-cpus", "1", "--disable-usage-stats", "--block"]
    ray_tmp = tempfile.mkdtemp(prefix="qray", dir="/tmp")    # short: Ray's unix socket paths must fit 107 bytes
    head = subprocess.Popen([RAY, "start", "--head", "--port", str(port), "--include-dashboard", "false",
                             "--temp-dir", ray_tmp, *common], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    second = None
    try:
        deadline = time.monotonic() + 90
        while subprocess.run([RAY, "status", "--address", address], env=env, capture_output=True).returncode:
            assert head.poll() is None and time.monotonic() < deadline, "the head did not start"
            time.sleep(1)
        second = subprocess.Popen([RAY, "start", "--address", address, *common], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        while "2 node" not in _nodes(address, env):
            assert second.poll() is None and time.monotonic() < deadline, "the second node was not admitted"
            time.sleep(1)

        fields = {"rollouts": 40, "shard_size": 4, "duration_s": 2.0}
        params_path = write_tiny(tmp_path / "params.yaml", executor="ray", workers=0, ray_address=address, **fields)
        out = tmp_path / "rollouts"
        proc = subprocess.Popen([sys.executable, str(REPO / "stages/collect.py"), str(params_path), str(out),
                                 str(tmp_path / "work"), str(tmp_path / "c.json"), str(tmp_path / "run.json")],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        nodes, lines, after_kill = set(), [], []
        for line in proc.stderr:                 # "... shard-00003.mcap (0 fell, 0 error) on HOST/NODE | ..."
            lines.append(line)
            match = re.search(r"\.mcap \(.*\) on (\S+) \|", line)
            if match and second.returncode is not None:
                after_kill.append(match.group(1))
            elif match:
                nodes.add(match.group(1))
            if len(nodes) == 2 and second.returncode is None:
                time.sleep(1.0)                  # the second node has taken its next shard meanwhile
                _kill_tree(second.pid)           # the second node's processes, by pid, mid-run
                second.wait()
        proc.wait(timeout=300)
        log = "".join(lines)
        assert proc.returncode == 0, log
        assert len(nodes) == 2, log              # shards were dispatched to both nodes
        assert after_kill and "40 rollouts, 40 ok" in log, log   # the run went on without the second node
        print(f"nodes: {sorted(nodes)}; after the kill: {len(after_kill)} shards on {sorted(set(after_kill))}; "
              f"{(tmp_path / 'run.json').read_text()}")
    finally:
        if second is not None:
            _kill_tree(second.pid)
        _kill_tree(head.pid)
        head.wait(timeout=30)
        shutil.rmtree(ray_tmp, ignore_errors=True)
    local = tmp_path / "local"
    collect(params_from_dict(tiny_raw(workers=1, **fields)), local, log=lambda line: None)
    assert pl.read_parquet(out / "index.parquet").equals(pl.read_parquet(local / "index.parquet"))
    for shard in sorted(local.glob("shard-*.mcap")):
        assert (out / shard.name).read_bytes() == shard.read_bytes()


def _nodes(address: str, env: dict) -> str:
    done = subprocess.run([RAY, "status", "--address", address], env=env, capture_output=True, text=True)
    active = done.stdout.split("Active:")[-1].split("Pending:")[0]
    return f"{active.count('node_')} node"

