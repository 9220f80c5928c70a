"""Record the compiled control tick along a real rollout (tests only).

:func:`capture_end_tick` wraps quad.control.tick_kernel.end_tick (looked up per call by the
controller), so the arrays it read and wrote at each tick can be checked against the numpy
references (reference_leg_control, Wbic.solve_reference).
"""

from __future__ import annotations

import inspect

import numpy as np

from quad.control import tick_kernel
from quad.control.locomotion import LocomotionController
from quad.sim.rollout import rollout

END_TICK_ARGS = tuple(inspect.signature(tick_kernel.end_tick.py_func).parameters)


def clamped_com_target(call: dict, clamp_m: float) -> np.ndarray:
    """The COM position target (3,) end_tick hands to WBIC at a captured tick: the reference, with
    xy kept within ``clamp_m`` of the robot (mpc.position_error_clamp_m)."""
    target = call["ref"][3:6].copy()
    target[:2] = np.clip(target[:2], call["x"][3:5] - clamp_m, call["x"][3:5] + clamp_m)
    return target


def capture_end_tick(params, *, q_diag, command_xy, duration_s, every=1):
    """Run a rollout; return (controller, [dict of end_tick's arguments by name: inputs as they
    were before the call, ``out_*`` as written by it] for every ``every``-th tick)."""
    original = tick_kernel.end_tick
    original_init = LocomotionController.__init__
    calls, controllers = [], []

    def end_tick(*args):
        named = zip(END_TICK_ARGS, args, strict=True)
        before = {name: (a.copy() if isinstance(a, np.ndarray) else a) for name, a in named}
        ok = original(*args)
        if len(controllers[-1].ticks_seen) % every == 0:
            for name, a in zip(END_TICK_ARGS, args, strict=True):
                if name.startswith("out_"):
                    before[name] = a.copy()
            before["ok"] = ok
            calls.append(before)
        controllers[-1].ticks_seen.append(1)
        return ok

    def init(self, *a, **k):
        original_init(self, *a, **k)
        self.ticks_seen = []
        controllers.append(self)

    try:
        tick_kernel.end_tick = end_tick
        LocomotionController.__init__ = init
        rollout(params=params, q_diag=q_diag, command_xy=command_xy, duration_s=duration_s)
    finally:
        tick_kernel.end_tick = original
        LocomotionController.__init__ = original_init
    return controllers[-1], calls
