"""Executors that run independent tasks (shards of a collection) on local processes or on Ray.

:func:`run_tasks` takes a picklable top-level function and a list of tasks, keeps at most
``max_in_flight_per_worker`` tasks per worker submitted (backpressure: results are handed
to ``on_done`` in the driver as they finish, in any order), and retries a task whose worker
process died (up to ``max_retries`` times). An exception raised *inside* a task is a bug of
the task, not of the machine, and is raised in the driver; tasks that can fail per item
(a rollout that diverges) must catch and record that themselves.

- ``local``: a process pool (fork start method: the workers inherit the imported modules),
  BLAS pinned to one thread per worker (quad/__init__.py).
- ``ray``: ``ray.init(address=...)``; ``''`` starts a local Ray with ``workers`` CPUs and no
  dashboard, ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT`` joins a running cluster. Ray 2.60
  cannot be held to loopback: ``ray.init`` and ``ray start`` replace a 127.0.0.1 node address by
  the routable one (services.resolve_ip_for_localhost) and its GCS and raylet listen on all
  interfaces; token authentication (``RAY_AUTH_MODE=token``) is what guards them (README).
  Results travel back through Ray's object store, so workers need no shared filesystem. Usage
  statistics are switched off. :func:`ray_session` is the one place Ray is started (and stopped,
  if it started it); a stage with several run_tasks calls holds one around them. A task whose worker or whole node died
  (WorkerCrashedError, NodeDiedError, ObjectLostError, ...) is resubmitted, to any node.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Literal


@dataclasses.dataclass(frozen=True)
class ExecutorSpec:
    """Where tasks run: kind ``local`` or ``ray``; workers 0 = all cores (or all cluster CPUs)."""

    kind: Literal["local", "ray"]
    workers: int
    ray_address: str = ""
    max_in_flight_per_worker: int = 2
    max_retries: int = 2


@dataclasses.dataclass
class RunStats:
    """What happened to the tasks: finished, and resubmitted after a worker died."""

    done: int = 0
    retried: int = 0


class WorkerLostError(RuntimeError):
    """A task's worker died more often than max_retries allows."""


def local_workers(workers: int) -> int:
    """The worker count a ``0`` (all cores) resolves to."""
    return workers or os.cpu_count() or 1


def run_tasks(fn: Callable[[Any], Any], tasks: Sequence[Any], spec: ExecutorSpec,
              on_done: Callable[[int, Any], None]) -> RunStats:
    """Run fn(task) for every task; on_done(task_index, result) in the driver as each finishes."""
    if not tasks:
        return RunStats()
    if spec.kind == "ray":
        return _run_ray(fn, tasks, spec, on_done)
    return _run_local(fn, tasks, spec, on_done)


def _run_local(fn, tasks, spec: ExecutorSpec, on_done) -> RunStats:
    stats = RunStats()
    workers = min(local_workers(spec.workers), len(tasks))
    pending = list(range(len(tasks)))[::-1]          # a stack: pop() takes the lowest index first
    attempts = [0] * len(tasks)
    context = multiprocessing.get_context("fork")
    while pending:
        pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_worker_init)
        in_flight: dict[Future, int] = {}
        lost: list[int] = []
        try:
            while (pending or in_flight) and not lost:
                while pending and len(in_flight) < workers * spec.max_in_flight_per_worker:
                    i = pending.pop()
                    attempts[i] += 1
                    in_flight[pool.submit(fn, tasks[i])] = i
                finished, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for future in finished:
                    i = in_flight.pop(future)
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        lost.append(i)
                        continue
                    on_done(i, result)
                    stats.done += 1
            if lost:                                   # every task still in flight went down with the pool
                lost.extend(in_flight.values())
                in_flight.clear()
                _check_retries(lost, attempts, spec.max_retries)
                stats.retried += len(lost)
                pending = sorted(pending + lost, reverse=True)
        finally:
            processes = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=not lost and not in_flight, cancel_futures=True)
            if lost or in_flight:
                for process in processes:
                    if process.is_alive():
                        process.kill()
    return stats


def _check_retries(pending: list[int], attempts: list[int], max_retries: int) -> None:
    for i in pending:
        if attempts[i] > max_retries:
            raise WorkerLostError(f"task {i}: its worker died {attempts[i]} times (max_retries = {max_retries})")


def _worker_init() -> None:
    """Workers leave SIGINT to the driver (which stops them) and die with it (Linux)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)                   # PR_SET_PDEATHSIG
    except OSError:
        pass


def executor_spec(collect, workers: int) -> ExecutorSpec:
    """The collection's executor (collect.executor, ray_address, max_in_flight_per_worker,
    max_retries: a quad.config CollectConfig) with a stage's own worker count."""
    return ExecutorSpec(kind=collect.executor, workers=workers, ray_address=collect.ray_address,
                        max_in_flight_per_worker=collect.max_in_flight_per_worker, max_retries=collect.max_retries)


@contextlib.contextmanager
def ray_session(spec: ExecutorSpec) -> Iterator[None]:
    """Hold one Ray session for the block: nothing for ``local``; for ``ray``, ``ray.init`` unless Ray
    is initialised already (spec.ray_address, or a local Ray with ``workers`` CPUs and no dashboard;
    usage statistics off), and ``ray.shutdown`` at the end only if this call started it. Every
    :func:`run_tasks` on Ray runs inside one; a stage that calls run_tasks several times (rounds)
    wraps them all in one, so Ray starts once."""
    if spec.kind != "ray":
        yield
        return
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        if spec.ray_address:
            ray.init(address=spec.ray_address, log_to_driver=False)
        else:
            ray.init(num_cpus=local_workers(spec.workers), include_dashboard=False, log_to_driver=False)
    try:
        yield
    finally:
        if started_here:
            ray.shutdown()


def _run_ray(fn, tasks, spec: ExecutorSpec, on_done) -> RunStats:
    with ray_session(spec):
        return _submit_ray(fn, tasks, spec, on_done)


def _submit_ray(fn, tasks, spec: ExecutorSpec, on_done) -> RunStats:
    import ray
    from ray import exceptions as rex

    lost_errors = (rex.WorkerCrashedError, rex.RayActorError, rex.NodeDiedError, rex.LocalRayletDiedError,
                   rex.ObjectLostError, rex.OwnerDiedError)
    in_flight: dict[Any, int] = {}
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        workers = min(spec.workers or cpus, cpus)
        remote = ray.remote(num_cpus=1, max_retries=0)(fn)
        stats = RunStats()
        pending = list(range(len(tasks)))[::-1]
        attempts = [0] * len(tasks)
        while pending or in_flight:
            while pending and len(in_flight) < workers * spec.max_in_flight_per_worker:
                i = pending.pop()
                attempts[i] += 1
                in_flight[remote.remote(tasks[i])] = i
            ready, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in ready:
                i = in_flight.pop(ref)
                try:
                    result = ray.get(ref)
                except lost_errors:
                    _check_retries([i], attempts, spec.max_retries)
                    stats.retried += 1
                    pending.append(i)
                    continue
                except ray.exceptions.RayTaskError as exc:
                    raise exc.as_instanceof_cause() from None
                on_done(i, result)
                stats.done += 1
        return stats
    except BaseException:
        for ref in list(in_flight):
            ray.cancel(ref, force=True)
        raise
