"""The one entry point of the DVC stage scripts: argument count, one-line errors, exit codes, signals.

A stage script is ``sys.exit(run_stage("name", main, __doc__))``, with ``main`` taking the paths of
its command line (each a positional parameter; its docstring's ``python stages/...`` line is the
usage). Then:

- a wrong argument count prints ``name: expected N arguments (A B C), got M; usage: python ...``
  and exits 2, before main runs;
- bad input (a params file that does not validate, a missing or unreadable input file, a table
  without the columns it needs, a corrupt model, shard or recording, a Ray address that does not
  answer in time: :data:`USER_ERRORS` and :data:`_MODULE_ERRORS`) prints one line ``name: message``
  on stderr and exits 2, with no traceback;
- SIGINT (Ctrl-C) exits 130 and SIGTERM 143, printing exactly one line ``name: interrupted`` (or
  ``name: interrupted (SIGTERM)``) and never a traceback (see :class:`Interrupts`); an int that
  main returns is the exit status (None: 0).

Outputs are written atomically by the stages (quad.store.io), so a failed or interrupted stage
leaves the previous outputs as they were; the ``with`` blocks of main (directory locks, pools,
Ray sessions) are left normally before the process ends, so locks are released and finished
shards kept.
"""

from __future__ import annotations

import atexit
import contextlib
import inspect
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator

from quad.config import ConfigError
from quad.config.fields import short

USER_ERRORS: tuple[type[BaseException], ...] = (ConfigError, OSError, ValueError)
"""Errors that mean "this input cannot be used", reported in one line (ModelFileError is a ValueError)."""
_MODULE_ERRORS = (("quad.study.collect", "CollectionError"), ("quad.recording.mcap_log", "RecordingError"),
                  ("quad.parallel", "WorkerLostError"), ("quad.parallel", "RayConnectError"),
                  ("polars.exceptions", "PolarsError"))
"""The error types of modules a stage may have imported (looked up only if imported: an error of a
module never imported cannot have been raised, and the stage script starts faster)."""
MAX_MESSAGE_CHARS = 400
RESEND_DELAY_S = 0.05
"""A swallowed interrupt's signal is sent again this long after (Interrupts._unraisable)."""
EXIT_STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}
"""128 + the signal number, as a shell reports a process the signal ended."""


def user_errors() -> tuple[type[BaseException], ...]:
    """USER_ERRORS plus the project's error types of the modules loaded so far."""
    extra = [getattr(sys.modules[m], name, None) for m, name in _MODULE_ERRORS if m in sys.modules]
    return USER_ERRORS + tuple(t for t in extra if isinstance(t, type))


def usage_line(usage: str) -> str:
    """The ``python stages/...`` line of a stage's docstring (or its first line)."""
    lines = [ln.strip() for ln in (usage or "").splitlines() if ln.strip()]
    return next((ln for ln in lines if ln.startswith("python ")), lines[0] if lines else "")


def one_line(exc: BaseException) -> str:
    """An exception's message on one line, at most MAX_MESSAGE_CHARS (polars' messages span several)."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    text = lines[0] if lines else type(exc).__name__
    return short(text, MAX_MESSAGE_CHARS, quote=False)


class Interrupts:
    """SIGINT and SIGTERM handling of a stage process, in three phases.

    - ``running`` (main runs): the first signal raises KeyboardInterrupt in the main thread, so the
      ``with`` blocks of main unwind (the pool is stopped, locks released, finished shards kept);
      inside :func:`deferred_interrupts` (a lock being taken or released) it waits for the end of
      that block.
    - ``cleaning`` (that KeyboardInterrupt unwinds): further signals are ignored, so the clean-up
      itself is never cut short and the interrupted line is printed once. A signal that finds a
      KeyboardInterrupt unwinding already (polars raises one of its own on SIGINT, before this
      handler has run) starts this phase without raising a second one, which would cut a
      ``__exit__`` (a lock's release) short.
    - ``finished`` (main returned, up to the end of the process): there is nothing left to clean
      up, so a signal prints the interrupted line and ends the process at once.

    Python swallows an exception raised where it cannot propagate (a ``__del__``, a weakref or C
    callback: "Exception ignored in ...", which numba's compiler gives often): the run would go on
    to its end with further signals ignored. Such a KeyboardInterrupt of ours reaches
    ``sys.unraisablehook``; the hook installed here sends the signal again, and the handler raises
    it once more (``resend``), where it propagates.

    An interrupted stage ends with :func:`leave`: stdio flushed, then ``os._exit(status)``. The
    interpreter's own shutdown (``threading._shutdown`` joining the process pool's manager thread,
    whose wake-up pipe a killed pool has closed already: the ``Bad file descriptor`` traceback)
    never runs, and all that matters is done by then. A child forked while these handlers are
    installed (a pool worker, before its initializer runs) keeps the default behaviour: SIGTERM
    ends it at once, SIGINT is the driver's business.
    """

    def __init__(self, name: str):
        self.name = name
        self.pid = os.getpid()
        self.phase = "running"
        self.signum: int | None = None
        self.deferred = 0
        self.pending = False
        self.resend = False
        self._previous: dict[int, object] = {}
        self._previous_hook = None

    def install(self) -> None:
        for signum in EXIT_STATUS:
            self._previous[signum] = signal.signal(signum, self._handle)
        self._previous_hook, sys.unraisablehook = sys.unraisablehook, self._unraisable

    def restore(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()
        if self._previous_hook is not None:
            sys.unraisablehook, self._previous_hook = self._previous_hook, None

    def _unraisable(self, unraisable) -> None:
        """sys.unraisablehook: our KeyboardInterrupt swallowed (see the class docstring): send the signal
        again, quietly; anything else goes to the previous hook."""
        ours = (isinstance(unraisable.exc_value, KeyboardInterrupt) and self.phase == "cleaning"
                and os.getpid() == self.pid)
        if not ours:
            (self._previous_hook or sys.__unraisablehook__)(unraisable)
            return
        self.resend = True
        # sent from another thread a moment later: sent here, the handler would run (and raise) in this hook
        timer = threading.Timer(RESEND_DELAY_S, os.kill, (self.pid, self.signum or signal.SIGINT))
        timer.daemon = True
        timer.start()

    def interrupted(self) -> None:
        """End the interrupted process: the interrupted line, then :func:`leave` (does not return)."""
        self.phase = "cleaning"
        if self.signum is None:                 # raised by some other handler (Python's default one)
            self.signum = signal.SIGINT
        leave(self.status(), self.line())

    def status(self) -> int:
        return EXIT_STATUS.get(self.signum or signal.SIGINT, 130)

    def line(self) -> str:
        suffix = " (SIGTERM)" if self.signum == signal.SIGTERM else ""
        return f"{self.name}: interrupted{suffix}"

    def _handle(self, signum: int, frame) -> None:
        if os.getpid() != self.pid:                     # a forked child that has not reset its handlers
            if signum == signal.SIGTERM:
                os._exit(EXIT_STATUS[signal.SIGTERM])
            return
        if self.phase == "cleaning":
            self.signum = self.signum or signum
            if self.resend:                     # the KeyboardInterrupt raised before was swallowed
                self.resend = False
                raise KeyboardInterrupt(signal.Signals(self.signum).name)
            return
        self.signum = signum
        if self.phase == "finished":
            leave(self.status(), self.line())
        if self.deferred:
            self.pending = True
            return
        self.phase = "cleaning"
        if isinstance(sys.exc_info()[1], KeyboardInterrupt):
            return                  # unwinding already: a library raised one itself (polars does, on SIGINT)
        raise KeyboardInterrupt(signal.Signals(signum).name)

    def end_deferral(self) -> None:
        """Leaving the outermost deferred block: raise the signal that came meanwhile."""
        if self.deferred == 0 and self.pending and self.phase == "running":
            self.pending = False
            self.phase = "cleaning"
            raise KeyboardInterrupt(signal.Signals(self.signum or signal.SIGINT).name)


_ACTIVE: list[Interrupts] = []
"""The Interrupts of the running stage (at most one), for :func:`deferred_interrupts`."""


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[None]:
    """A block that a stage's SIGINT/SIGTERM does not cut in two (a lock file being taken or given back):
    the signal is acted on when the block ends. Outside a stage (no run_stage handlers) it does nothing."""
    active = _ACTIVE[-1] if _ACTIVE and _ACTIVE[-1].pid == os.getpid() else None
    if active is None:
        yield
        return
    active.deferred += 1
    try:
        yield
    finally:
        active.deferred -= 1
    active.end_deferral()


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Block SIGINT and SIGTERM in this thread for the block (a stage's imports): a signal waits for the
    block's end and is acted on then, as usual. Processes started inside inherit the block, so a
    library's probe started at import (glfw, which mujoco imports, runs ``python -c`` to read its
    version) is not killed half-started by a Ctrl-C to the process group ("Fatal Python error ...")."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, set(EXIT_STATUS))
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def leave(status: int, line: str) -> None:
    """Print line on stderr, flush stdio and end the process with status, skipping the interpreter's
    shutdown (see :class:`Interrupts`)."""
    with contextlib.suppress(Exception):
        print(line, file=sys.stderr)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(status)


def run_stage(name: str, main: Callable[..., object], usage: str, argv: list[str] | None = None) -> int:
    """Run ``main(*argv)`` as stage ``name``; the exit status (see the module docstring).

    With ``argv`` None (a stage script) it does not return: it ends the process (:func:`finish`), so
    that the handlers are in place to the very end (the interpreter's own shutdown would put the
    default ones back while modules are torn down, and a signal then would end the process without
    a word). With an explicit ``argv`` (a test, in-process) it returns the status, or ends the process
    if interrupted, and puts the previous handlers back."""
    args = sys.argv[1:] if argv is None else list(argv)
    interrupts = Interrupts(name)
    _ACTIVE.append(interrupts)
    start = time.perf_counter()
    try:
        status = _run(name, main, usage, args, interrupts)
    finally:
        interrupts.phase = "finished"
        _ACTIVE.remove(interrupts)
        if argv is not None:
            interrupts.restore()
    if status == 0:
        record_stage_time(name, time.perf_counter() - start)
    if argv is None:
        finish(status)
    return status


STAGE_TIMES_ENV = "QUAD_STAGE_TIMES"
"""If set, the path of a JSON-lines file to which every stage that ends well appends its wall time
(``make repro`` sets data/.stage-times.jsonl; bench/bench_study.py reads it). A measurement, so never a
DVC output: the same study gives the same outputs whatever it records."""


def record_stage_time(name: str, wall_s: float) -> None:
    """Append {"stage", "wall_s", "end_utc"} to the file named by QUAD_STAGE_TIMES, if set; a failure to
    write it is one warning line, never the stage's failure."""
    path = os.environ.get(STAGE_TIMES_ENV)
    if not path:
        return
    line = json.dumps({"stage": name, "wall_s": round(wall_s, 3),
                       "end_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
    try:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "a") as f:
            f.write(line + "\n")
    except OSError as exc:
        print(f"{name}: could not record its time in {path} ({STAGE_TIMES_ENV}): {exc}", file=sys.stderr)


def finish(status: int) -> None:
    """End a stage process that ran to its end as the interpreter would (threads joined, atexit
    functions run, stdio flushed), but with the stage's handlers still installed, then ``os._exit``."""
    with contextlib.suppress(Exception):
        threading._shutdown()             # what Py_Finalize runs first: threading's exit hooks, joins
    with contextlib.suppress(Exception):
        atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(status)


def _run(name: str, main: Callable[..., object], usage: str, args: list[str], interrupts: Interrupts) -> int:
    """run_stage's checks and main under the installed handlers; every path but a bug's traceback ends
    in phase ``finished`` inside the ``try``, so a signal at any moment is caught here or by the handler."""
    try:
        interrupts.install()
        error = _argument_error(name, main, usage, args)
        if error:
            print(error, file=sys.stderr)
            interrupts.phase = "finished"
            return 2
        try:
            status = main(*args)
        except Exception as exc:
            if interrupts.phase == "cleaning":      # what became of the interrupt (an extension module
                interrupts.interrupted()            # being imported turns it into an ImportError)
            if not isinstance(exc, user_errors()):
                raise
            print(f"{name}: {one_line(exc)}", file=sys.stderr)
            interrupts.phase = "finished"
            return 2
        if interrupts.phase == "cleaning":          # a signal came, and its interrupt was lost on the way
            interrupts.interrupted()
        interrupts.phase = "finished"
    except KeyboardInterrupt:
        interrupts.interrupted()
    return status if isinstance(status, int) else 0


def _argument_error(name: str, main: Callable[..., object], usage: str, args: list[str]) -> str:
    """The one-line complaint about the command line, or '' when it fits main."""
    names = [p.name.upper() for p in inspect.signature(main).parameters.values()
             if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if len(args) != len(names):
        return f"{name}: expected {len(names)} arguments, got {len(args)}; usage: {usage_line(usage)}"
    empty = [n for n, a in zip(names, args, strict=True) if not a.strip()]
    if empty:
        return f"{name}: {empty[0]} is empty; usage: {usage_line(usage)}"
    return ""
