"""Binding a compiled kernel to the arguments a caller passes it every call.

A numba dispatcher works out the numba type of every argument on every call (about 60 ns an
argument, measured here); the tick kernels run 1170 times per 2 s rollout. A caller that passes
the same objects every call (arrays refilled in place) binds the kernel to them once
(:func:`bind_kernel`): the compiled overload for their types is looked up then, with numba's
type checks, and called directly afterwards, the same machine code without the lookup.
Arguments of other types must not be passed to what it returns (its wrapper unboxes them as
the types it was compiled for); the objects it was bound to, refilled in place, are fine.

``QUAD_PLAIN_DISPATCH=1`` in the environment (or ``plain=True``) makes :func:`bind_kernel`
return the dispatcher itself: numba's ordinary per-call dispatch, for checking that both give
the same bytes.

The lookup (numba.typeof of every argument, then the dispatcher's overload table) costs about
25 us an argument; entry points are therefore kept per dispatcher (the object, not its id) and
per *signature key*: for an ndarray its dtype, ndim, contiguity, writeability and alignment
(what numba's array type is made of), for a Python or numpy scalar its type (and, for an int,
whether it fits int64), for a tuple its elements' keys, for a ctypes function its argument and
result types. Any other argument is typed by numba at every bind.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Callable, Hashable, Sequence

import numba
import numpy as np
from numba.core.dispatcher import Dispatcher

PLAIN_DISPATCH_ENV = "QUAD_PLAIN_DISPATCH"
_INT64_MIN, _INT64_MAX = -(2 ** 63), 2 ** 63 - 1
_SCALAR_TYPES = (float, bool, np.float64, np.int64, np.bool_)
# The base class of every ctypes foreign function (a CDLL's, a CFUNCTYPE's), reached through the
# public CFUNCTYPE rather than by its private name.
_CTYPES_FUNCTION = ctypes.CFUNCTYPE(None).__mro__[1]
_entry_points: dict[tuple, Callable] = {}


def plain_dispatch() -> bool:
    """Whether the environment asks for numba's plain dispatch (QUAD_PLAIN_DISPATCH=1)."""
    return os.environ.get(PLAIN_DISPATCH_ENV, "0") == "1"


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
    if t is tuple:
        keys = tuple(signature_key(a) for a in arg)
        return None if None in keys else (t, keys)
    if isinstance(arg, _CTYPES_FUNCTION):
        return (t, tuple(arg.argtypes or ()), arg.restype)
    return None


def bind_kernel(kernel, args: Sequence, *, plain: bool | None = None) -> Callable:
    """What to call ``kernel`` with ``args`` (the same objects, refilled in place) through: its
    compiled entry point for their types (compiled, or loaded from the on-disk cache, now if need
    be), or ``kernel`` itself for plain dispatch (``plain``, default: :func:`plain_dispatch`) or
    when it is not a numba dispatcher (a test's wrapper, say)."""
    if not isinstance(kernel, Dispatcher) or (plain_dispatch() if plain is None else plain):
        return kernel
    keys = tuple(signature_key(a) for a in args)
    if None in keys:
        return kernel.compile(tuple(numba.typeof(a) for a in args))
    cache_key = (kernel, keys)
    found = _entry_points.get(cache_key)
    if found is None:
        found = _entry_points[cache_key] = kernel.compile(tuple(numba.typeof(a) for a in args))
    return found
