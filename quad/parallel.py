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
  statistics are switched off. Joining an address gives up after ``ray_connect_timeout_s``
  (:class:`RayConnectError`, one line in a stage; see :func:`_ray_init`). :func:`ray_session` is
  the one place Ray is started (and stopped, if it started it); a stage with several run_tasks
  calls holds one around them. A task whose worker or whole node died
  (WorkerCrashedError, NodeDiedError, ObjectLostError, ...) is resubmitted, to any node.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import logging
import multiprocessing
import os
import signal
import socket
import threading
import time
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
    ray_connect_timeout_s: float | None = None
    """Joining ray_address gives up after this long (:class:`RayConnectError`); None: DEFAULT_RAY_CONNECT_TIMEOUT_S."""


@dataclasses.dataclass
class RunStats:
    """What happened to the tasks: finished, and resubmitted after a worker died."""

    done: int = 0
    retried: int = 0


class WorkerLostError(RuntimeError):
    """A task's worker died more often than max_retries allows."""


def one_line(exc: BaseException) -> str:
    """The first non-empty line of an exception's message (Ray's span several)."""
    return next((ln.strip() for ln in str(exc).splitlines() if ln.strip()), type(exc).__name__)


class RayConnectError(ConnectionError):
    """The Ray address did not answer within the connect timeout (named in the message)."""


DEFAULT_RAY_CONNECT_TIMEOUT_S = 30.0
PROBE_INTERVAL_S = 0.25
"""Pause between two connection attempts to a Ray address that refused one."""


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
            _stop_pool(pool, clean=not lost and not in_flight)
    return stats


def _stop_pool(pool: ProcessPoolExecutor, *, clean: bool) -> None:
    """Shut the pool down: wait for it when it is idle (clean), else cancel, kill its workers and wait
    (a few seconds at most) for its manager thread, so that no thread of it outlives the pool (at
    interpreter shutdown it would write to a wake-up pipe closed already: a traceback)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=clean, cancel_futures=True)
    if clean:
        return
    for process in processes:
        if process.is_alive():
            process.kill()
    if manager is not None:
        manager.join(timeout=5.0)


def _check_retries(pending: list[int], attempts: list[int], max_retries: int) -> None:
    for i in pending:
        if attempts[i] > max_retries:
            raise WorkerLostError(f"task {i}: its worker died {attempts[i]} times (max_retries = {max_retries})")


def _worker_init() -> None:
    """Workers leave SIGINT to the driver (which stops them), end quietly on SIGTERM (the default:
    no handler of the driver's, no traceback) and die with the driver (Linux)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)                   # PR_SET_PDEATHSIG
    except OSError:
        pass


def executor_spec(collect, workers: int) -> ExecutorSpec:
    """The collection's executor (collect.executor, ray_address, max_in_flight_per_worker,
    max_retries: a quad.config CollectConfig) with a stage's own worker count."""
    return ExecutorSpec(kind=collect.executor, workers=workers, ray_address=collect.ray_address,
                        max_in_flight_per_worker=collect.max_in_flight_per_worker, max_retries=collect.max_retries,
                        ray_connect_timeout_s=collect.ray_connect_timeout_s)


_OWN_RAY_SESSION = [False]
"""True while a :func:`ray_session` of this process holds a local Ray it started (Ray's own state is
per process too): its ray.shutdown stops every task, so an interrupted run cancels none."""


@contextlib.contextmanager
def ray_session(spec: ExecutorSpec) -> Iterator[None]:
    """Hold one Ray session for the block: nothing for ``local``; for ``ray``, start Ray unless it is
    initialised already (:func:`_ray_init`), and ``ray.shutdown`` at the end only if this call started
    it. Every :func:`run_tasks` on Ray runs inside one; a stage that calls run_tasks several times
    (rounds) wraps them all in one, so Ray starts once."""
    if spec.kind != "ray":
        yield
        return
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        _ray_init(spec)
        _OWN_RAY_SESSION[0] = not spec.ray_address
    try:
        yield
    finally:
        if started_here:
            _OWN_RAY_SESSION[0] = False
            ray.shutdown()


def _ray_init(spec: ExecutorSpec) -> None:
    """``ray.init``: spec.ray_address within spec.ray_connect_timeout_s, or a local Ray with ``workers``
    CPUs and no dashboard; usage statistics off, worker logs not copied to the driver.

    Joining an address has a deadline, and nothing in it can block past it: first the address
    (``HOST:PORT``, the GCS, or ``ray://HOST:PORT``, the client server) is probed with TCP connects
    (each bounded, retried every PROBE_INTERVAL_S; ``auto`` is not probed), then ``ray.init`` runs in
    a daemon thread that the main thread waits for until the deadline. ray.init itself would retry
    an unreachable GCS for ever. Past the deadline: :class:`RayConnectError`; the thread, if any, is
    left to the end of the process. The main thread waits in short slices, so SIGINT and SIGTERM
    are acted on at once; and as ray.init does not run in the main thread, it installs no SIGTERM
    handler of its own (in the main thread it would replace the stage's, see quad.stage).

    A local Ray is started in the main thread (:func:`_init_local`): the processes ray.init starts
    die with the thread that started them (PR_SET_PDEATHSIG), so a helper thread would take them
    down as it ends."""
    if not spec.ray_address:
        _init_local(local_workers(spec.workers))
        return
    timeout_s = spec.ray_connect_timeout_s or DEFAULT_RAY_CONNECT_TIMEOUT_S
    deadline = time.monotonic() + timeout_s
    endpoint = _ray_endpoint(spec.ray_address)
    if endpoint is not None:
        _probe(endpoint, spec.ray_address, timeout_s, deadline)
    _init_in_thread(deadline, spec.ray_address, timeout_s, address=spec.ray_address, log_to_driver=False)


def _init_local(cpus: int) -> None:
    """ray.init of a local Ray with cpus CPUs, in the main thread, keeping its SIGTERM handler.

    ray.init replaces the SIGTERM handler by one of its own (``sys.exit(15)``); the previous one is
    put back when it returns, and a SIGTERM that came meanwhile is handed to it (a stage's handler:
    exit 143, see quad.stage)."""
    import ray

    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGTERM) if main else None
    try:
        ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False)
    except SystemExit as exc:
        if exc.code == signal.SIGTERM and callable(previous):
            previous(signal.SIGTERM, None)
        raise
    finally:
        if main and previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _ray_endpoint(address: str) -> tuple[str, int] | None:
    """(host, port) that a Ray address connects to first; None for ``auto`` (found by Ray itself)."""
    text = address.strip()
    if text.startswith("ray://"):
        text = text[len("ray://"):]
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host.strip("[]") or "127.0.0.1", int(port)


def _probe(endpoint: tuple[str, int], address: str, timeout_s: float, deadline: float) -> None:
    """TCP-connect to endpoint until it accepts, or raise RayConnectError at the deadline."""
    reason = "no answer"
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise RayConnectError(f"ray address {address}: not reachable within {timeout_s:g} s "
                                  f"({reason}; collect.ray_connect_timeout_s); is the cluster up?")
        try:
            with socket.create_connection(endpoint, timeout=min(left, 2.0)):
                return
        except OSError as exc:
            reason = exc.strerror or type(exc).__name__
        time.sleep(max(0.0, min(PROBE_INTERVAL_S, deadline - time.monotonic())))


class _SigtermWarningFilter(logging.Filter):
    """Drops ray.init's warning that it set no SIGTERM handler (by design: see _ray_init)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("SIGTERM handler is not set")


def _init_in_thread(deadline: float, shown: str, timeout_s: float, **kwargs) -> None:
    """ray.init(**kwargs) in a daemon thread, joining a running Ray; the main thread waits till the
    deadline. shown: the address in messages."""
    import ray

    outcome: dict[str, BaseException | None] = {}

    def target() -> None:
        try:
            ray.init(**kwargs)
            outcome["error"] = None
        except BaseException as exc:        # handed to the main thread
            outcome["error"] = exc

    worker_logger = logging.getLogger("ray._private.worker")
    quiet = _SigtermWarningFilter()
    worker_logger.addFilter(quiet)
    try:
        thread = threading.Thread(target=target, name="ray-init", daemon=True)
        thread.start()
        while thread.is_alive():
            left = min(0.1, deadline - time.monotonic())
            if left <= 0:
                raise RayConnectError(f"ray address {shown}: ray.init did not connect within {timeout_s:g} s "
                                      "(collect.ray_connect_timeout_s); is it a Ray cluster, and up?")
            thread.join(left)
    finally:
        worker_logger.removeFilter(quiet)
    error = outcome.get("error")
    if isinstance(error, ConnectionError):
        raise RayConnectError(f"ray address {shown}: {one_line(error)}") from None
    if error is not None:
        raise error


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
        # A Ray this run started is stopped by ray.shutdown (ray_session) right after: no cancel, which
        # raced a task's reply on its way (Ray 2.60's driver aborted on "Tried to complete task that was
        # not pending", task_manager.cc, in about one interrupt in three). On a cluster this run joined,
        # the tasks are cancelled without force (a KeyboardInterrupt in the task's worker).
        if not _OWN_RAY_SESSION[0]:
            for ref in list(in_flight):
                ray.cancel(ref, force=False)
        raise
