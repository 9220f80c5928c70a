"""The WBIC's cost per control tick, on the ticks of real rollouts, measured in one run.

    .venv/bin/python bench/bench_wbic.py [--params params.yaml] [--repeats 5] [--hot 1]

Records the compiled controller's second half-tick (quad.control.tick_kernel.end_tick) at every
tick of three closed-loop 2 s WBIC rollouts under the reference Q (rollout(fused=False), which
looks the kernel up at every tick: the same rollout bit for bit), then, in one compiled loop over
the recorded ticks (no Python between them), times:
  * the WBIC alone (quad.control.wbic.kernel.wbic: task stack, relaxation QP, torques);
  * end_tick with WBIC and with J^T f (leg control and the rest of the half-tick beside it).
Prints the mean per tick of each, --repeats passes, and the relaxation QP's iterations per tick.
--hot N runs each recorded tick N times in a row: its inputs then come from the cache, as in a rollout,
where one observation record is refilled every tick (N = 1: each tick's inputs fresh from memory).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from quad.config import load_params, q_from_set
from quad.control import tick_kernel
from quad.control.wbic.kernel import wbic
from quad.sim.rollout import rollout

COMMANDS = ((0.5, 0.3), (0.7, 0.0), (0.0, -0.6))


@njit
def _wbic_all(obs, buf, p_com_des_W, wg, iterations, hot):
    for k in range(obs.shape[0]):
        for _ in range(hot):
            _, iterations[k] = wbic(obs[k], buf[k], p_com_des_W[k], wg[0])


@njit
def _end_tick_all(use_wbic, obs, buf, mem, lg, wg, v_cmd_W, hot):
    for k in range(obs.shape[0]):
        for _ in range(hot):     # a repeat sees the memory record the one before left (a timing, not a replay)
            tick_kernel.end_tick(use_wbic, obs[k:k + 1], buf[k:k + 1], mem[k:k + 1], lg, wg, v_cmd_W[k])


def record_ticks(params, q: np.ndarray) -> dict:
    """end_tick's record arguments at every tick of the rollouts, stacked: obs, buf, mem (T,) as it
    found them, v_cmd_W (T, 3), the gains records lg and wg (1,); and the WBIC's own inputs: buf as
    end_tick left it (buf_wbic: this tick's MPC forces and swing targets, which it writes before the
    WBIC reads them) and the COM target (T, 3) (the reference's, clamped as end_tick clamps it)."""
    calls, real = [], tick_kernel.end_tick

    def spy(use_wbic, obs, buf, mem, lg, wg, v_cmd_W):
        before = (obs.copy(), buf.copy(), mem.copy(), lg, wg, v_cmd_W.copy())
        ok = real(use_wbic, obs, buf, mem, lg, wg, v_cmd_W)
        calls.append((*before, buf.copy()))    # after: the forces and swing targets the WBIC read
        return ok

    tick_kernel.end_tick = spy
    try:
        for command in COMMANDS:
            rollout(params=params, q_diag=q, command_xy=command, duration_s=2.0, fused=False)
    finally:
        tick_kernel.end_tick = real
    obs, buf, mem, buf_wbic = (np.concatenate([c[i] for c in calls]) for i in (0, 1, 2, 6))
    clamp = calls[0][3][0]["position_error_clamp_m"]
    p_com = buf_wbic["reference"][:, 3:6].copy()
    p_com[:, :2] = np.clip(p_com[:, :2], buf_wbic["state"][:, 3:5] - clamp, buf_wbic["state"][:, 3:5] + clamp)
    return {"obs": obs, "buf": buf, "mem": mem, "lg": calls[0][3], "wg": calls[0][4],
            "v_cmd_W": np.array([c[5] for c in calls]), "buf_wbic": buf_wbic, "p_com_des_W": p_com}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--hot", type=int, default=1, help="runs of each recorded tick in a row")
    args = ap.parse_args()
    params = load_params(args.params).with_stance("wbic")
    r = record_ticks(params, np.array(q_from_set(params, "reference")))
    n = r["obs"].shape[0]
    iterations = np.zeros(n, dtype=np.int64)
    timings = {"wbic": [], "end_tick wbic": [], "end_tick jtf": []}
    for rep in range(args.repeats + 1):                   # the first pass compiles
        for name, run in (
                ("wbic", lambda: _wbic_all(r["obs"], r["buf_wbic"].copy(), r["p_com_des_W"], r["wg"], iterations,
                                           args.hot)),
                ("end_tick wbic", lambda: _end_tick_all(True, r["obs"], r["buf"].copy(), r["mem"].copy(), r["lg"],
                                                        r["wg"], r["v_cmd_W"], args.hot)),
                ("end_tick jtf", lambda: _end_tick_all(False, r["obs"], r["buf"].copy(), r["mem"].copy(), r["lg"],
                                                       r["wg"], r["v_cmd_W"], args.hot))):
            start = time.perf_counter()
            run()
            if rep:
                timings[name].append((time.perf_counter() - start) / (n * args.hot))
    print(f"{n} recorded WBIC ticks ({len(COMMANDS)} rollouts of 2 s, Q reference), {args.repeats} passes, "
          f"each tick {args.hot} times in a row")
    for name, values in timings.items():
        print(f"  {name:<16} {np.mean(values) * 1e6:6.2f} us per tick (min {np.min(values) * 1e6:.2f})")
    counts = np.bincount(iterations)
    print("  relaxation QP iterations per tick: " + ", ".join(f"{i}: {c}" for i, c in enumerate(counts) if c))


if __name__ == "__main__":
    main()
