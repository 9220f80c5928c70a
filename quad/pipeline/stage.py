"""The one entry point of the DVC stage scripts: argument count, one-line errors, exit codes.

A stage script is ``sys.exit(run_stage("name", main, __doc__))``, with ``main`` taking the paths of
its command line (each a positional parameter; its docstring's ``python stages/...`` line is the
usage). Then:

- a wrong argument count prints ``name: expected N arguments (A B C), got M; usage: python ...``
  and exits 2, before main runs;
- bad input (a params file that does not validate, a missing or unreadable input file, a table
  without the columns it needs, a corrupt model, shard or recording: :data:`USER_ERRORS`) prints
  one line ``name: message`` on stderr and exits 2, with no traceback;
- Ctrl-C exits 130; an int that main returns is the exit status (None: 0).

Outputs are written atomically by the stages (quad.pipeline.io), so a failed stage leaves the
previous outputs as they were.
"""

from __future__ import annotations

import inspect
import sys
from collections.abc import Callable

import polars as pl

from quad.config import ConfigError
from quad.config.fields import short

USER_ERRORS: tuple[type[BaseException], ...] = (ConfigError, OSError, ValueError, pl.exceptions.PolarsError)
"""Errors that mean "this input cannot be used", reported in one line (ModelFileError is a ValueError)."""
_MODULE_ERRORS = (("quad.pipeline.collect", "CollectionError"), ("quad.recording.mcap_log", "RecordingError"),
                  ("quad.parallel", "WorkerLostError"))
"""The project's own error types of modules a stage may have imported (looked up only if imported)."""
MAX_MESSAGE_CHARS = 400


def user_errors() -> tuple[type[BaseException], ...]:
    """USER_ERRORS plus the project's error types of the modules loaded so far."""
    extra = [getattr(sys.modules[m], name) for m, name in _MODULE_ERRORS if m in sys.modules]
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


def run_stage(name: str, main: Callable[..., object], usage: str, argv: list[str] | None = None) -> int:
    """Run ``main(*argv)`` as stage ``name``; returns the exit status (see the module docstring)."""
    args = sys.argv[1:] if argv is None else list(argv)
    names = [p.name.upper() for p in inspect.signature(main).parameters.values()
             if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if len(args) != len(names):
        print(f"{name}: expected {len(names)} arguments, got {len(args)}; usage: {usage_line(usage)}",
              file=sys.stderr)
        return 2
    empty = [n for n, a in zip(names, args, strict=True) if not a.strip()]
    if empty:
        print(f"{name}: {empty[0]} is empty; usage: {usage_line(usage)}", file=sys.stderr)
        return 2
    try:
        status = main(*args)
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if not isinstance(exc, user_errors()):
            raise
        print(f"{name}: {one_line(exc)}", file=sys.stderr)
        return 2
    return status if isinstance(status, int) else 0
