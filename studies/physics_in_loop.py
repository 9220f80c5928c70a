"""What MuJoCo's step costs inside the closed loop, against the same steps alone (docs/performance.md).

    .venv/bin/python studies/physics_in_loop.py [--params params.yaml] [--repeats 5]

Runs closed-loop 2 s WBIC rollouts under the reference Q one tick a call (rollout(interval=False),
the same rollout bit for bit), with every mujoco.mj_step timed, then replays each rollout's
torques open loop from the same standing start, one mj_step at a time through the same timed
call, alternating. Prints the mean step in each and, for the closed loop, the mean by the tick's
place in the MPC interval (0: the step right after the MPC solve). The replay must follow the
closed loop's trunk position tick for tick (else it stops: the comparison would be void). Run it on
an idle machine: the figures are per step, microseconds.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from quad.config import load_params, q_from_set
from quad.sim.rollout import rollout, standing_robot

COMMANDS = ((0.5, 0.3), (0.7, 0.0), (0.0, -0.6), (-0.35, 0.3), (0.0, 0.0))


class TimedStep:
    """mujoco.mj_step with each call's wall time kept (seconds, in call order)."""

    def __init__(self, step):
        self.step, self.times = step, []

    def __call__(self, model, data):
        start = time.perf_counter()
        self.step(model, data)
        self.times.append(time.perf_counter() - start)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    params = load_params(args.params).with_stance("wbic")
    if params.sim.physics_steps_per_tick != 1:
        raise SystemExit("studies/physics_in_loop.py: sim.physics_steps_per_tick must be 1 (one step a tick)")
    q = np.array(q_from_set(params, "reference"))
    per_mpc = params.ticks_per_mpc
    real_step = mujoco.mj_step
    rollout(params=params, q_diag=q, command_xy=(0.5, 0.3), duration_s=0.5, interval=False)   # compile
    loop, alone, by_phase = [], [], np.zeros(per_mpc)
    try:
        for i in range(args.repeats):
            timed = mujoco.mj_step = TimedStep(real_step)
            result = rollout(params=params, q_diag=q, command_xy=COMMANDS[i % len(COMMANDS)], duration_s=2.0,
                             interval=False)
            mujoco.mj_step = real_step
            loop_s = np.array(timed.times)
            loop.append(loop_s.mean())
            by_phase += np.bincount(np.arange(loop_s.size) % per_mpc, weights=loop_s) / (loop_s.size / per_mpc)
            robot, data = standing_robot(params)
            timed = TimedStep(real_step)
            actuators, qp = robot.actuator_idx.ravel(), robot.free_qpos
            base_pos_W = np.empty_like(result.base_pos_W)
            for tick, tau_Nm in enumerate(result.tau_Nm):
                base_pos_W[tick] = data.qpos[qp:qp + 3]
                data.ctrl[actuators] = tau_Nm
                timed(robot.model, data)
            alone.append(np.mean(timed.times))
            if not np.array_equal(base_pos_W, result.base_pos_W):
                raise SystemExit("studies/physics_in_loop.py: the replay left the closed loop's trajectory "
                                 "(a rollout with settling, noise or a disturbance?)")
    finally:
        mujoco.mj_step = real_step
    loop_us, alone_us = np.mean(loop) * 1e6, np.mean(alone) * 1e6
    print(f"{args.repeats} rollouts of 2 s, WBIC, Q reference, {per_mpc} ticks per MPC solve")
    print(f"  mj_step in the closed loop   {loop_us:6.1f} us")
    print(f"  mj_step alone (replay)       {alone_us:6.1f} us   (loop / alone {loop_us / alone_us:.2f})")
    phases = ", ".join(f"{p}: {v * 1e6 / args.repeats:.1f}" for p, v in enumerate(by_phase))
    print(f"  in the loop, by the tick's place after the MPC solve (us): {phases}")


if __name__ == "__main__":
    main()
