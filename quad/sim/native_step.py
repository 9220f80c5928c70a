"""MuJoCo's ``mj_step`` as a C function that compiled code can call (quad.sim.loop_kernels.run_ticks).

The rollout loop steps the physics once a tick. Called from Python, each tick also pays for the
two compiled calls around it, whose 30-odd array arguments numba unboxes at every call; with the
step callable from compiled code, the ticks between two MPC solves run in one compiled call.

:data:`MJ_STEP` is ``mj_step(const mjModel*, mjData*)`` of the very library the ``mujoco``
bindings load (``libmujoco.so*`` beside the package: the same loaded copy, so the same code and the
same global state), taking the two structs' addresses (``MjModel._address``, ``MjData._address``).
It computes what ``mujoco.mj_step`` computes, bit for bit (tests/test_rollout.py). It is None where
no such library file is found (another packaging of MuJoCo): the rollout then steps from Python.

What the bindings add around the call and this path does not: a MuJoCo *error* (not a warning:
warnings, such as an unstable simulation's reset, behave the same) raises a Python exception
there and would abort the process here. mj_step raises none for a model that loaded, short of
running out of its arena (``mjData`` memory), which the packaged robots never come near.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco


def _load_mj_step():
    found = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*"))
    if not found:
        return None
    step = ctypes.CDLL(str(found[0])).mj_step
    step.argtypes = (ctypes.c_void_p, ctypes.c_void_p)
    step.restype = None
    return step


MJ_STEP = _load_mj_step()
"""ctypes ``mj_step`` (model address, data address), or None (step from Python)."""
