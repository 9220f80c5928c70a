import ctypes

import numba
import numpy as np
from numba import njit

from quad.control.compiled import bind_kernel, signature_key


def _arguments():
    read_only = np.zeros(3)
    read_only.flags.writeable = False
    block = np.zeros((4, 6))
    return [np.zeros(3), block, block.T, block[:, 1], block[::2], block[:, :3], np.zeros(1), np.zeros((1, 1)),
            np.zeros((0, 3)), np.zeros(3, dtype=bool), np.zeros(3, dtype=np.int64), np.zeros(3, dtype=np.float32),
            read_only, 1, -7, 2 ** 63, 2.0, True, np.float64(1.0), np.int64(1), np.bool_(True),
            (1, 2), (1, 2.0), (2 ** 63, 1), (np.zeros(3), block.T, (True, np.zeros(2))), (), _step_c(),
            _step_c(ctypes.c_int)]


def _step_c(arg=ctypes.c_void_p):
    """A ctypes function of the C library (what quad.sim.native_step hands to compiled code): abs."""
    f = ctypes.CDLL(None).abs
    f.argtypes, f.restype = (arg,), ctypes.c_int
    return f


def test_equal_signature_keys_mean_equal_numba_types():
    """The cache is sound only if the key determines numba's type: any two arguments with the same
    key must have the same numba type. (A key may be finer than the type: a 1-d array that is both C
    and F contiguous, a float and a numpy float64; that only keeps one more entry point.)"""
    by_key = {}
    for arg in _arguments():
        key = signature_key(arg)
        assert key is not None
        by_key.setdefault(key, set()).add(numba.typeof(arg))
    assert all(len(types) == 1 for types in by_key.values()), by_key
    layouts = {t.layout for types in by_key.values() for t in types if isinstance(t, numba.types.Array)}
    assert layouts == {"C", "F", "A"}


def test_unknown_argument_types_have_no_key():
    assert signature_key((1, np.matrix(np.zeros((2, 2))))) is None
    assert signature_key(object()) is None
    assert signature_key(np.matrix(np.zeros((2, 2)))) is None   # an ndarray subclass


@njit(cache=False)
def _scale(x, factor):
    return x * factor


def test_entry_point_is_kept_per_signature_and_runs_the_kernel():
    a = bind_kernel(_scale, (np.ones(3), 2.0), plain=False)
    assert a is not _scale
    assert bind_kernel(_scale, (np.zeros(3), 5.0), plain=False) is a
    assert bind_kernel(_scale, (np.ones((2, 2)), 2.0), plain=False) is not a
    np.testing.assert_array_equal(a(np.arange(3.0), 2.0), [0.0, 2.0, 4.0])


def test_plain_dispatch_switch_returns_the_dispatcher(monkeypatch):
    monkeypatch.setenv("QUAD_PLAIN_DISPATCH", "1")
    assert bind_kernel(_scale, (np.ones(3), 2.0)) is _scale
    monkeypatch.setenv("QUAD_PLAIN_DISPATCH", "0")
    assert bind_kernel(_scale, (np.ones(3), 2.0)) is not _scale
