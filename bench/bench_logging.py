"""Cost of logging rollouts to MCAP at the collection rate, measured in one run.

    .venv/bin/python bench/bench_logging.py [--n 10] [--every-ticks 13]

For n rollouts of 2 s it prints the median rollout wall time, the median time to log it
(subsample + protobuf + MCAP with zstd chunks) into a shard, their ratio (target <= 15 %),
the bytes per rollout, and the projected size of a 45,000-rollout collection.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from quad.config import load_params
from quad.recording.mcap_log import ShardWriter, from_result
from quad.sampling import draw_q_and_command
from quad.sim.rollout import rollout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--every-ticks", type=int, default=None, help="default: recording.collection_every_ticks")
    args = ap.parse_args()
    params = load_params(args.params)
    every = args.every_ticks or params.recording.collection_every_ticks
    rollout(params=params, q_diag=np.full(12, 10.0), command_xy=(0.3, 0.0), duration_s=0.3)  # warm up
    sim_s, log_s = [], []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        with ShardWriter(path, foxglove=params.recording.foxglove_in_collections) as writer:
            for i in range(args.n):
                q, command = draw_q_and_command(seed=0, index=i, q_range=(0.1, 100.0), vx_range=(-0.7, 0.7),
                                                vy_range=(-0.6, 0.6))
                result = rollout(params=params, q_diag=q, command_xy=command, duration_s=2.0)
                start = time.perf_counter()
                writer.add(i, from_result(result, every_ticks=every, meta={"q": q.tolist(), "command": command}))
                log_s.append(time.perf_counter() - start)
                sim_s.append(result.wall_s)
        size = path.stat().st_size
    sim, log = float(np.median(sim_s)), float(np.median(log_s))
    print(f"{args.n} rollouts of 2 s, logged every {every} ticks, Foxglove channels: "
          f"{params.recording.foxglove_in_collections}")
    print(f"rollout wall (median)        {sim * 1e3:8.1f} ms")
    print(f"logging (median)             {log * 1e3:8.1f} ms")
    print(f"logging / rollout            {100 * log / sim:8.1f} %   (target <= 15 %)")
    print(f"bytes per rollout            {size / args.n / 1e3:8.1f} kB")
    print(f"45,000 rollouts              {size / args.n * 45000 / 1e9:8.2f} GB")


if __name__ == "__main__":
    main()
