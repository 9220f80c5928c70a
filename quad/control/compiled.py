"""Calling a compiled kernel without numba's per-call type dispatch.

A numba dispatcher works out the numba type of every argument on every call (about 60 ns an
argument, measured here); the tick kernels take 20-60 arguments, 1170 times per 2 s rollout.
When a caller passes the same objects every tick (arrays refilled in place), it can look the
compiled overload up once, for the types of those arguments, and call its entry point
directly: the same machine code, without the lookup. Arguments of other types must not be
passed to it (its wrapper unboxes them as the types it was compiled for).

The lookup itself (numba.typeof of every argument, then the dispatcher's overload table)
costs about 0.5 ms for 20 arguments, four times per rollout; entry points are therefore kept
per kernel and per *signature key*: for an ndarray its dtype, ndim, contiguity, writeability
and alignment (what numba's array type is made of), for a Python or numpy scalar its type
(and, for an int, whether it fits int64). Any other argument is typed by numba every time.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence

import numba
import numpy as np
from numba.core.dispatcher import Dispatcher

_INT64_MIN, _INT64_MAX = -(2 ** 63), 2 ** 63 - 1
_SCALAR_TYPES = (float, bool, np.float64, np.int64, np.bool_)
_entry_points: dict[tuple, Callable] = {}


def signature_key(arg) -> Hashable | None:
    """What numba's type of ``arg`` depends on, as a hashable key; None if not known here."""
    t = type(arg)
    if t is np.ndarray:
        f = arg.flags
        return (t, arg.dtype, arg.ndim, f.c_contiguous, f.f_contiguous, f.writeable, f.aligned)
    if t is int:
        return (t, _INT64_MIN <= arg <= _INT64_MAX)
    if t in _SCALAR_TYPES:
        return t
    return None


def entry_point(kernel, args: Sequence) -> Callable:
    """The compiled entry point of numba dispatcher ``kernel`` for the types of ``args``
    (compiled, or loaded from the on-disk cache, now if need be); ``kernel`` itself if it is
    not a numba dispatcher (a test's wrapper, say)."""
    if not isinstance(kernel, Dispatcher):
        return kernel
    keys = tuple(signature_key(a) for a in args)
    if None in keys:
        return kernel.compile(tuple(numba.typeof(a) for a in args))
    cache_key = (id(kernel), keys)
    found = _entry_points.get(cache_key)
    if found is None:
        found = _entry_points[cache_key] = kernel.compile(tuple(numba.typeof(a) for a in args))
    return found
