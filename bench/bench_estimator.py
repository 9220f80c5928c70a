"""The state estimator's cost, and a rollout's behind the sensor boundary, measured in one run.

    .venv/bin/python bench/bench_estimator.py [--params params.yaml] [--repeats 5] [--duration 2]

Prints, from one process:
  * the Kalman filter's step (quad.estimation.kalman.filter_step: predict, 28 scalar corrections),
    median us over 2000 calls (target <= 10 us);
  * the controller's side of a tick beside it (quad.estimation.sensed: the filter, two passes of the
    controller's MuJoCo model, the locomotion tick) and the simulator's sensor read, us a tick;
  * a 2 s rollout (``--duration``) with estimation.mode: estimator, and with truth (the fused path of the study),
    median wall s over the repeats, each over the open-loop replay of its own torques through
    MuJoCo (the physics alone): the ratios (target <= 1.8 with the estimator; truth's beside it).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
from bench_controller import replay  # bench/ is the script's folder: on sys.path

from quad.config import load_params, q_from_set
from quad.estimation import kalman
from quad.estimation.sensed import SensedController
from quad.sim.rollout import rollout, standing_robot
from quad.sim.sensors import Sensors

COMMAND = (0.5, 0.0)


def filter_step_us(params, calls: int = 2000) -> float:
    rng = np.random.default_rng(0)
    noise = kalman.noise_record(params.estimation, params.sim.control_tick_s)
    filt = kalman.initial_filter(np.zeros(3), np.zeros(3), rng.normal(size=(4, 3)), params.estimation)
    args = (filt, np.eye(3), rng.normal(size=3), np.array([0.0, 0.0, -9.81]), rng.normal(size=(4, 3)),
            rng.normal(size=(4, 3)), np.array([1.0, 0.0, 0.0, 1.0]), params.sim.control_tick_s, 0.01, noise)
    kalman.filter_step(*args)
    times = []
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(calls):
            kalman.filter_step(*args)
        times.append((time.perf_counter() - start) / calls * 1e6)
    return float(np.median(times))


def tick_parts_us(params, ticks: int = 300) -> tuple[float, float]:
    """(sensor read, controller tick) us a tick, standing still under the estimator."""
    robot, data = standing_robot(params)
    sensors = Sensors(params, robot, data, seed=0)
    sensed = SensedController(params, q_diag=np.array(q_from_set(params, "reference")))
    sensed.start(sensors.read(0))
    record = sensors.read(0)
    read_s = tick_s = 0.0
    for tick in range(ticks):
        t0 = time.perf_counter()
        sensors.read(tick, record)
        t1 = time.perf_counter()
        sensed.tick(record, tick, np.zeros(2))
        t2 = time.perf_counter()
        read_s, tick_s = read_s + (t1 - t0), tick_s + (t2 - t1)
    return read_s / ticks * 1e6, tick_s / ticks * 1e6


def rollout_ratio(params, repeats: int, duration_s: float) -> tuple[float, float]:
    """(median rollout wall s, median rollout / replay ratio) of a rollout of duration_s at COMMAND."""
    q = np.array(q_from_set(params, "reference"))
    walls, ratios = [], []
    for _ in range(repeats):
        result = rollout(params=params, q_diag=q, command_xy=COMMAND, duration_s=duration_s, seed=0)
        replay_s, _ = replay(params, result.tau_Nm)
        walls.append(result.wall_s)
        ratios.append(result.wall_s / replay_s)
    return float(np.median(walls)), float(np.median(ratios))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration", type=float, default=2.0, help="rollout length, s (the target is for 2 s)")
    args = ap.parse_args()
    truth = load_params(args.params)
    sensed = dataclasses.replace(truth, estimation=dataclasses.replace(truth.estimation, mode="estimator"))
    rollout_ratio(sensed, 1, args.duration)     # compile and warm both paths before timing
    rollout_ratio(truth, 1, args.duration)
    print(f"Kalman filter step: {filter_step_us(sensed):.1f} us (target <= 10 us)")
    read_us, tick_us = tick_parts_us(sensed)
    print(f"sensor read (simulator side): {read_us:.1f} us a tick; controller tick behind the boundary "
          f"(filter, controller model, locomotion): {tick_us:.1f} us")
    wall_e, ratio_e = rollout_ratio(sensed, args.repeats, args.duration)
    wall_t, ratio_t = rollout_ratio(truth, args.repeats, args.duration)
    d = args.duration
    print(f"{d:g} s rollout, estimator: {wall_e:.3f} s, {ratio_e:.2f} physics replays (target <= 1.8 at 2 s)")
    print(f"{d:g} s rollout, truth:     {wall_t:.3f} s, {ratio_t:.2f} physics replays")


if __name__ == "__main__":
    main()
