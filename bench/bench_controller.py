"""Controller speed, measured in one run, for both ground-force controllers.

    .venv/bin/python bench/bench_controller.py [--params params.yaml] [--repeats 5]

For control.stance = jtf and wbic it prints, from the same process and the same rollouts:
  * median MPC build + solve time at the configured horizon (target <= 0.08 ms), with the
    open-loop physics tick of the same rollouts beside it;
  * the mean cost of the rollout's two compiled calls per tick (quad.sim.loop_kernels: observation
    and the controller's first half-tick; its second half, the torques into ctrl, the log row), and
    of the MPC amortised over its ticks, from a second pass over the same rollouts with those
    calls timed (the first pass, untimed, gives the rollout figures);
  * wall time of a 2 s closed-loop rollout (median over repeats), and of the same rollout run one
    tick a call, stepped from Python (rollout(interval=False): the loop before run_ticks);
  * wall time of replaying that rollout's recorded joint torques open loop through
    MuJoCo for the same number of steps (mujoco.rollout: the cost of the physics alone);
  * their ratios (target <= 1.6);
  * the same two loops for a rollout pushed 30 N s at 1 s (sim.disturbance, as the robust study's
    rollouts are): run_ticks returns to Python at the push's first and last tick only.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from quad.config import load_params, q_from_set
from quad.sim import rollout as rollout_module
from quad.sim.disturbance import with_disturbance
from quad.sim.rollout import rollout, standing_robot

TICK_CALLS = rollout_module._tick_calls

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


def timed_tick_halves() -> dict[str, list[float]]:
    """Wrap the rollout's two per-tick calls (quad.sim.rollout._tick_calls: observation + first
    half-tick; second half-tick + ctrl + log row) to collect their wall times, in seconds."""
    costs: dict[str, list[float]] = {"before": [], "after": []}
    original = rollout_module._tick_calls

    def timed(fn, into):
        def call(tick, *args):
            start = time.perf_counter()
            out = fn(tick, *args)
            into.append(time.perf_counter() - start)
            return out
        return call

    def tick_calls(*args, **kwargs):
        before, before_args, after, after_args = original(*args, **kwargs)
        return timed(before, costs["before"]), before_args, timed(after, costs["after"]), after_args

    rollout_module._tick_calls = tick_calls
    return costs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--q", default="reference")
    args = ap.parse_args()
    base = load_params(args.params)
    q = np.array(q_from_set(base, args.q))
    print(f"horizon {base.mpc.horizon_steps}, Q={args.q}, {args.repeats} rollouts of 2 s per controller "
          f"(default control.stance = {base.control.stance})")
    for kind in ("jtf", "wbic"):
        params = base.with_stance(kind)
        rollout(params=params, q_diag=q, command_xy=(0.5, 0.3), duration_s=0.5)  # compile and warm caches
        walls, walls_by_tick, raws, solves = [], [], [], []
        pushed = with_disturbance(params, push_impulse_Ns=30.0, push_time_s=1.0, push_duration_s=0.1,
                                  push_random_direction=True)
        walls_pushed = {True: [], False: []}
        for i in range(args.repeats):
            for by_interval in (True, False):
                run = rollout(params=pushed, q_diag=q, command_xy=COMMANDS[i % len(COMMANDS)], duration_s=2.0,
                              seed=i, interval=by_interval)
                walls_pushed[by_interval].append(run.wall_s)
            result = rollout(params=params, q_diag=q, command_xy=COMMANDS[i % len(COMMANDS)], duration_s=2.0)
            walls.append(result.wall_s)
            walls_by_tick.append(rollout(params=params, q_diag=q, command_xy=COMMANDS[i % len(COMMANDS)],
                                         duration_s=2.0, interval=False).wall_s)
            raws.append(replay(params, result.tau_Nm)[0])
            solves.append(result.mpc_solve_s)
        ticks = len(result.time_s)
        wall, wall_by_tick, raw = (float(np.median(w)) for w in (walls, walls_by_tick, raws))
        costs = timed_tick_halves()            # then the same rollouts once more, their two per-tick calls timed
        for i in range(args.repeats):
            rollout(params=params, q_diag=q, command_xy=COMMANDS[i % len(COMMANDS)], duration_s=2.0, interval=False)
        rollout_module._tick_calls = TICK_CALLS
        mpc_ms = np.median(np.concatenate(solves)) * 1e3
        mean_mpc_us = np.mean(np.concatenate(solves)) * 1e6 / params.ticks_per_mpc
        before_us, after_us = (np.mean(costs[k]) * 1e6 for k in ("before", "after"))
        print(f"\n[{kind}] {ticks} ticks per rollout")
        print(f"  MPC build+solve median      {mpc_ms:8.3f} ms   (target <= 0.08); "
              f"physics tick {raw / ticks * 1e3:.3f} ms")
        print(f"  per tick, mean: observation + first half-tick {before_us:.1f} us, second half + ctrl + log row "
              f"{after_us:.1f} us, MPC amortised {mean_mpc_us:.1f} us")
        print(f"  closed-loop 2 s rollout     {wall * 1e3:8.1f} ms   ({wall / ticks * 1e6:.0f} us per tick)")
        print(f"  the same, one tick a call   {wall_by_tick * 1e3:8.1f} ms   "
              f"({wall_by_tick / ticks * 1e6:.0f} us per tick)")
        print(f"  open-loop physics replay    {raw * 1e3:8.1f} ms   ({raw / ticks * 1e6:.0f} us per tick)")
        print(f"  rollout / physics ratio     {wall / raw:8.2f}      (target <= 1.6); one tick a call "
              f"{wall_by_tick / raw:.2f}")
        pushed_wall, pushed_by_tick = (float(np.median(walls_pushed[k])) for k in (True, False))
        print(f"  pushed 30 N s at 1 s        {pushed_wall * 1e3:8.1f} ms   one tick a call "
              f"{pushed_by_tick * 1e3:.1f} ms (ratio {pushed_wall / pushed_by_tick:.2f})")

if __name__ == "__main__":
    main()
