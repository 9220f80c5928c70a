"""Collection throughput: rollouts per second for 1 and 2 local workers (and Ray), measured in one run.

    .venv/bin/python bench/bench_collect.py [--rollouts 40] [--shard-size 5] [--ray]

Runs the real collect stage (quad.study.collect.collect: simulate, log to MCAP shards,
rebuild the index) on the first N rollouts of params.yaml's collection (default duration,
2 s) into a temporary folder, once per executor setting. Prints rollouts/s, the speedup over
one worker, the projected wall time of params.yaml's collect.rollouts, and the cost of a resume
that finds every shard there (the full verification of kept shards) relative to simulating them. Run it on an idle
machine: a concurrent collection halves what it measures.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from quad.config import load_params
from quad.sim.rollout import rollout
from quad.study.collect import collect


def _hms(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 3600}h{s % 3600 // 60:02d}m"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--rollouts", type=int, default=40)
    ap.add_argument("--shard-size", type=int, default=5)
    ap.add_argument("--ray", action="store_true", help="also measure a local Ray with 2 workers")
    args = ap.parse_args()
    params = load_params(args.params)
    target = params.collect.rollouts
    rollout(params=params, q_diag=np.full(12, 10.0), command_xy=(0.3, 0.0), duration_s=0.3)  # compile kernels
    settings = [("local", 1), ("local", 2)] + ([("ray", 2)] if args.ray else [])
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    rates = {}
    print(f"{args.rollouts} rollouts of {params.collect.duration_s} s (shards of {args.shard_size}), "
          f"{os.cpu_count()} cores")
    for kind, workers in settings:
        c = dataclasses.replace(params.collect, rollouts=args.rollouts, shard_size=args.shard_size, executor=kind,
                                workers=workers)
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            collect(dataclasses.replace(params, collect=c), tmp, log=lambda line: None)
            wall = time.perf_counter() - start
            if (kind, workers) == ("local", 1):  # a resume with every shard there: full verification only
                start = time.perf_counter()
                _, run = collect(dataclasses.replace(params, collect=c), tmp, log=lambda line: None)
                check = time.perf_counter() - start
                size_mb = sum(f.stat().st_size for f in Path(tmp).glob("shard-*.mcap")) / 1e6
                print(f"resume of {run.shards_kept} kept shards ({size_mb:.1f} MB, sha256 + metadata checked): "
                      f"{check:.2f} s, {check / wall:.4f} of simulating them")
        rates[(kind, workers)] = args.rollouts / wall
        rate = rates[(kind, workers)]
        print(f"{kind:5s} {workers} worker(s): {wall:6.1f} s, {rate:5.2f} rollouts/s, "
              f"speedup {rate / rates[('local', 1)]:.2f}, {target} rollouts in {_hms(target / rate)}")


if __name__ == "__main__":
    main()
