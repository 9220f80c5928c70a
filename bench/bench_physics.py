"""MuJoCo's constraint Jacobian, dense vs sparse, on the Go2's walking contacts, measured in one run.

    .venv/bin/python bench/bench_physics.py [--params params.yaml] [--repeats 5]

Records the joint torques of closed-loop 2 s rollouts (the packaged model, control.stance of
params), then replays each open loop through mujoco.rollout from the same standing start with
``opt.jacobian`` dense and sparse, alternating. Prints the median wall time of each, their ratio,
and the largest difference between the two replays' qpos (the same solver on other matrices:
rounding only). go2.xml sets jacobian="sparse" because of this measurement.
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np
from bench_controller import COMMANDS, replay  # bench/ is on sys.path when this script runs

from quad.config import load_params, q_from_set
from quad.sim.rollout import rollout

JACOBIANS = {"dense": mujoco.mjtJacobian.mjJAC_DENSE, "sparse": mujoco.mjtJacobian.mjJAC_SPARSE}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--q", default="reference")
    args = ap.parse_args()
    params = load_params(args.params)
    q = np.array(q_from_set(params, args.q))
    walls: dict[str, list[float]] = {name: [] for name in JACOBIANS}
    max_diff = 0.0
    steps = 0
    for i in range(args.repeats):
        result = rollout(params=params, q_diag=q, command_xy=COMMANDS[i % len(COMMANDS)], duration_s=2.0)
        steps = result.tau_Nm.shape[0] * params.sim.physics_steps_per_tick
        qpos = {}
        for name, jacobian in JACOBIANS.items():
            wall_s, qpos[name] = replay(params, result.tau_Nm, jacobian=jacobian)
            walls[name].append(wall_s)
        max_diff = max(max_diff, float(np.max(np.abs(qpos["dense"] - qpos["sparse"]))))
    dense, sparse = (float(np.median(walls[name])) for name in JACOBIANS)
    print(f"{args.repeats} replays of {steps} physics steps (control.stance = {params.control.stance})")
    print(f"  dense Jacobian : {dense * 1e3:6.1f} ms  ({dense / steps * 1e6:.1f} us a step)")
    print(f"  sparse Jacobian: {sparse * 1e3:6.1f} ms  ({sparse / steps * 1e6:.1f} us a step)")
    print(f"  dense / sparse : {dense / sparse:.2f}")
    print(f"  largest |qpos dense - qpos sparse| over the replays: {max_diff:.2e}")


if __name__ == "__main__":
    main()
