"""Every velocity-grid node walked behind the sensor boundary (estimation.mode: estimator), one Q set.

    .venv/bin/python studies/estimator_grid.py [--q reference] [--duration 10] [--workers 2] [--out FILE.json]
    .venv/bin/python studies/estimator_grid.py --held-out     # commands off the grid and the built-in profiles

For each of the grid's nodes (grid.vx_range_mps x grid.vy_range_mps every grid.step_mps: 195 on the
default grid) one rollout of ``--duration`` s with the default sensors and latency, seed 0: whether
it fell, and the estimate's errors after the first gait cycle (base velocity RMS, m/s; height RMS,
m). Printed: falls, the worst errors over every node and over the baselines' tuned nodes
(quad.methods.baselines.nodes_for: 25 on the default params). ``--held-out``: instead, HELD_OUT
(commands between the grid's nodes) and every built-in command profile (quad.sim.profile). Needs no
pipeline output.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import time

import numpy as np

from quad.config import load_params, q_from_set
from quad.methods.baselines import nodes_for
from quad.sim.profile import BUILTINS, resolve
from quad.sim.rollout import rollout
from quad.sim.summary import estimate_errors

HELD_OUT = ((0.35, -0.25), (-0.45, 0.15), (0.65, 0.35), (0.05, -0.55))
"""Commands between the grid's nodes (none of them a node of a 0.1 m/s grid)."""


def grid_nodes(params) -> list[tuple[float, float]]:
    g = params.grid
    vx = np.round(np.arange(g.vx_range_mps[0], g.vx_range_mps[1] + 1e-9, g.step_mps), 6)
    vy = np.round(np.arange(g.vy_range_mps[0], g.vy_range_mps[1] + 1e-9, g.step_mps), 6)
    return [(float(x), float(y)) for x in vx for y in vy]


def walk(task: tuple) -> dict:
    """One rollout under the estimator: task (params path, Q set, duration s, (vx, vy) or a profile name)."""
    params_path, q_name, duration_s, node = task
    params = load_params(params_path)
    params = dataclasses.replace(params, estimation=dataclasses.replace(params.estimation, mode="estimator"))
    profile = resolve(node, duration_s) if isinstance(node, str) else None
    command = tuple(profile(0.0).tolist()) if profile is not None else node
    result = rollout(params=params, q_diag=np.array(q_from_set(params, q_name)), command_xy=command,
                     duration_s=duration_s, seed=0, profile=profile)
    errors = estimate_errors(result, params)
    return {"vx": command[0], "vy": command[1], "profile": node if profile is not None else None,
            "fell": bool(result.fell), "fall_time_s": result.fall_time_s,
            "velocity_rms_mps": errors["estimate_velocity_rms_mps"], "height_rms_m": errors["estimate_height_rms_m"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--q", default="reference", help="a Q set of mpc.q_sets")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="write every node's row here (JSON)")
    ap.add_argument("--held-out", action="store_true", help="HELD_OUT and the built-in profiles instead of the grid")
    args = ap.parse_args()
    params = load_params(args.params)
    nodes = [*HELD_OUT, *BUILTINS] if args.held_out else grid_nodes(params)
    tuned = {(round(x, 6), round(y, 6)) for x, y in nodes_for(params)}
    tasks = [(args.params, args.q, args.duration, node) for node in nodes]
    start, rows = time.perf_counter(), []
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        for i, row in enumerate(pool.imap(walk, tasks), 1):
            rows.append(row)
            errors = ("" if row["velocity_rms_mps"] is None       # a fall within the first gait cycle
                      else f" v_rms={row['velocity_rms_mps']:.3f} h_rms={row['height_rms_m']:.4f}")
            print(f"{i}/{len(tasks)} {row['profile'] or ''} ({row['vx']:+.2f}, {row['vy']:+.2f}) fell={row['fell']}"
                  f"{errors} [{time.perf_counter() - start:.0f} s]", flush=True)
    at_tuned = [r for r in rows if r["profile"] is None and (round(r["vx"], 6), round(r["vy"], 6)) in tuned
                and r["velocity_rms_mps"] is not None]
    falls = [(r["vx"], r["vy"], r["fall_time_s"]) for r in rows if r["fell"]]
    walked = [r for r in rows if not r["fell"]]
    print(f"Q {args.q}, {args.duration:g} s: {len(rows) - len(falls)} of {len(rows)} nodes walk; falls: {falls}")
    for name, part in (("every node that walks", walked), (f"the {len(at_tuned)} tuned nodes", at_tuned)):
        if part:
            print(f"{name}: worst velocity RMS {max(r['velocity_rms_mps'] for r in part):.3f} m/s, "
                  f"worst height RMS {max(r['height_rms_m'] for r in part) * 1e3:.1f} mm")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
