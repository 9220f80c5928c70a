"""The entry point shared by the DVC stage scripts: argument count, clear errors, exit codes.

A stage script is ``sys.exit(run_stage("name", main, USAGE))``: bad input (a params file that
does not validate, a missing or unreadable input file, a table without the columns it needs)
prints one line ``name: message`` on stderr and exits 2, with no traceback; Ctrl-C exits 130.
Outputs are written atomically by the stages (quad.pipeline.io), so a failed stage leaves the
previous outputs as they were.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import polars as pl

from quad.config import ConfigError


def run_stage(name: str, main: Callable[..., object], usage: str, argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    n_params = main.__code__.co_argcount
    if len(args) != n_params:
        print(f"{name}: expected {n_params} arguments, got {len(args)}\nusage: {usage}", file=sys.stderr)
        return 2
    try:
        main(*args)
    except (ConfigError, OSError, ValueError, pl.exceptions.PolarsError) as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
    return 0
