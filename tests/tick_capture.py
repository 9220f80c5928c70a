"""Record the compiled control tick along a real rollout (tests only).

:func:`capture_end_tick` wraps quad.control.tick_kernel.end_tick (looked up at every tick by a
rollout run with fused=False, whose results are those of the fused one) and names what it read
and wrote at each tick (the fields of the observation's, tick buffers', memory's and gains'
records), so they can be checked against the
numpy references of quad.reference (reference_leg_control, Wbic.solve_reference).
"""

from __future__ import annotations

import numpy as np

from quad.control import layout, tick_kernel
from quad.control.locomotion import LocomotionController
from quad.sim.rollout import rollout

END_TICK_ARGS = ("use_wbic", "obs", "buf", "mem", "lg", "wg", "v_cmd_W")
TICK_AS_OUTS = {"state": "x", "reference": "ref", "com_W": "com_W", "tau_Nm": "out_tau", "forces_W": "out_forces_W",
                "forces_mpc_W": "out_forces_mpc_W", "p_foot_des_W": "out_p_des_W", "v_foot_des_W": "out_v_des_W",
                "foothold_W": "out_foothold_W", "qd_plan": "out_qd_plan", "qdd": "out_qdd", "contact": "contact",
                "since_touchdown": "since_touchdown"}
MEMORY_AS = {"forces_W": "plan_forces_W", "p_xy_des_W": "p_xy_des_W", "liftoff_W": "liftoff_W",
             "yaw_des_rad": "yaw_des_rad", "was_contact": "was_contact"}


def _named(args) -> dict:
    """end_tick's arguments by name (copies): the observation's fields, the tick buffers' (outputs
    as ``out_*``), the controller memory's, the gains (``leg.*``, ``wbic.*``), use_wbic, v_cmd_W."""
    packed = dict(zip(END_TICK_ARGS, args, strict=True))
    named = {"use_wbic": packed["use_wbic"], "v_cmd_W": packed["v_cmd_W"]}
    named.update(layout.views(packed["obs"]))
    named.update((TICK_AS_OUTS[k], v) for k, v in layout.views(packed["buf"]).items())
    named.update((MEMORY_AS[k], v) for k, v in layout.views(packed["mem"]).items())
    named.update((f"leg.{k}", v) for k, v in layout.views(packed["lg"]).items())
    named.update((f"wbic.{k}", v) for k, v in layout.views(packed["wg"]).items())
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in named.items()}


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
        before = _named(args)
        ok = original(*args)
        if len(controllers[-1].ticks_seen) % every == 0:
            after = _named(args)
            before.update({k: v for k, v in after.items() if k.startswith("out_")})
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
        rollout(params=params, q_diag=q_diag, command_xy=command_xy, duration_s=duration_s, fused=False)
    finally:
        tick_kernel.end_tick = original
        LocomotionController.__init__ = original_init
    return controllers[-1], calls
