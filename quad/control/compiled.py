"""Calling a compiled kernel without numba's per-call type dispatch.

A numba dispatcher works out the numba type of every argument on every call (about 60 ns an
argument, measured here); the tick kernels take 20-60 arguments, 1170 times per 2 s rollout.
When a caller passes the same objects every tick (arrays refilled in place), it can look the
compiled overload up once, for the types of those arguments, and call its entry point
directly: the same machine code, without the lookup. Arguments of other types must not be
passed to it (its wrapper unboxes them as the types it was compiled for).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numba
from numba.core.dispatcher import Dispatcher


def entry_point(kernel, args: Sequence) -> Callable:
    """The compiled entry point of numba dispatcher ``kernel`` for the types of ``args``
    (compiled, or loaded from the on-disk cache, now if need be); ``kernel`` itself if it is
    not a numba dispatcher (a test's wrapper, say)."""
    if not isinstance(kernel, Dispatcher):
        return kernel
    return kernel.compile(tuple(numba.typeof(a) for a in args))
