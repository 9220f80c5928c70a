"""quad.parallel.ray_session: nothing for local; starts Ray only if needed and stops only what it started."""

from __future__ import annotations

import os

import pytest

from quad.parallel import ExecutorSpec, local_workers, ray_session, run_tasks


def _squares(spec: ExecutorSpec) -> dict[int, int]:
    """run_tasks of a function Ray's workers can import (quad's, not this module's)."""
    out: dict[int, int] = {}
    run_tasks(local_workers, [1, 4, 9], spec, out.__setitem__)
    return out


def test_local_session_does_not_start_ray():
    ray = pytest.importorskip("ray")
    assert not ray.is_initialized()
    with ray_session(ExecutorSpec("local", 2)):
        assert not ray.is_initialized()
        assert _squares(ExecutorSpec("local", 2)) == {0: 1, 1: 4, 2: 9}
    assert not ray.is_initialized()


def test_session_starts_and_stops_ray_but_leaves_an_initialised_one_running():
    ray = pytest.importorskip("ray")
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    spec = ExecutorSpec("ray", 1)
    assert not ray.is_initialized()
    with ray_session(spec):                                   # started here: stopped at the end
        assert ray.is_initialized() and ray.cluster_resources()["CPU"] == 1
        with ray_session(spec):                               # nested: leaves the outer one running
            assert _squares(spec) == {0: 1, 1: 4, 2: 9}       # run_tasks' own session: nested too
        assert ray.is_initialized()
        assert _squares(spec) == {0: 1, 1: 4, 2: 9}
        assert ray.is_initialized()
    assert not ray.is_initialized()
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:                                                      # initialised by someone else: never shut down
        with ray_session(spec):
            assert _squares(spec) == {0: 1, 1: 4, 2: 9}
        assert ray.is_initialized()
    finally:
        ray.shutdown()
