"""Controller speed, measured in one run, for both ground-force controllers.

    .venv/bin/python bench/bench_controller.py [--params params.yaml] [--repeats 5]

For control.stance = jtf and wbic it prints, from the same process and the same rollouts:
  * median MPC build + solve time at the configured horizon (target <= 0.5 ms);
  * median controller cost of a tick without an MPC solve (gait, swing, stance or WBIC);
  * wall time of a 2 s closed-loop rollout (median over repeats);
  * wall time of replaying that rollout's recorded joint torques open loop through
    MuJoCo for the same number of steps (mujoco.rollout: the cost of the physics alone);
  * their ratio (target <= 4).
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from quad.config import load_params, q_from_set
from quad.control.locomotion import BoundTick
from quad.sim.rollout import rollout, standing_robot

COMMANDS = ((0.5, 0.3), (0.7, 0.0), (0.0, -0.6), (-0.35, 0.3), (0.0, 0.0))


def replay(params, tau_Nm: np.ndarray, *, jacobian: int | None = None) -> tuple[float, np.ndarray]:
    """Open-loop replay of per-tick torques (T, 12) from the same standing start, optionally with
    another ``opt.jacobian`` than the model's; returns (wall s, qpos (T * physics steps, nq))."""
    robot, data = standing_robot(params)
    model = robot.model
    if jacobian is not None:
        model.opt.jacobian = jacobian
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state0, spec)
    ctrl = np.zeros((tau_Nm.shape[0], model.nu))
    ctrl[:, robot.actuator_idx.ravel()] = tau_Nm
    ctrl = np.repeat(ctrl, params.sim.physics_steps_per_tick, axis=0)
    start = time.perf_counter()
    states, _ = mj_rollout.rollout(model, data, state0[None], ctrl[None])
    wall_s = time.perf_counter() - start
    return wall_s, states[0, :, 1:1 + model.nq]


def timed_step_costs() -> list[float]:
    """Wrap BoundTick.__call__ to collect the wall time of ticks without an MPC solve."""
    costs: list[float] = []
    original = BoundTick.__call__

    def call(self, tick):
        start = time.perf_counter()
        solved = original(self, tick)
        if not solved:
            costs.append(time.perf_counter() - start)
        return solved

    BoundTick.__call__ = call
    return costs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--q", default="reference")
    args = ap.parse_args()
    base = load_params(args.params)
    q = np.array(q_from_set(base, args.q))
    step_costs = timed_step_costs()
    print(f"horizon {base.mpc.horizon_steps}, Q={args.q}, {args.repeats} rollouts of 2 s per controller "
          f"(default control.stance = {base.control.stance})")
    for kind in ("jtf", "wbic"):
        params = base.with_stance(kind)
        rollout(params=params, q_diag=q, command_xy=(0.5, 0.3), duration_s=0.5)  # compile and warm caches
        step_costs.clear()
        walls, raws, solves = [], [], []
        for i in range(args.repeats):
            result = rollout(params=params, q_diag=q, command_xy=COMMANDS[i % len(COMMANDS)], duration_s=2.0)
            walls.append(result.wall_s)
            raws.append(replay(params, result.tau_Nm)[0])
            solves.append(result.mpc_solve_s)
        ticks = len(result.time_s)
        wall, raw = float(np.median(walls)), float(np.median(raws))
        print(f"\n[{kind}] {ticks} ticks per rollout")
        print(f"  MPC build+solve median      {np.median(np.concatenate(solves)) * 1e3:8.3f} ms   (target <= 0.5)")
        print(f"  controller tick (no MPC)    {np.median(step_costs) * 1e6:8.1f} us   median")
        print(f"  closed-loop 2 s rollout     {wall * 1e3:8.1f} ms   ({wall / ticks * 1e6:.0f} us per tick)")
        print(f"  open-loop physics replay    {raw * 1e3:8.1f} ms   ({raw / ticks * 1e6:.0f} us per tick)")
        print(f"  rollout / physics ratio     {wall / raw:8.2f}      (target <= 4)")


if __name__ == "__main__":
    main()
