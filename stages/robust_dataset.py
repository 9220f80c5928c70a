"""DVC stage `robust_dataset`: error norms, fall label and disturbance draw of every robust rollout.

    python stages/robust_dataset.py PARAMS ROLLOUTS_DIR DATASET_PARQUET

As stage `dataset` (the folder proves itself first; a mismatch is one line, exit 2, and
DATASET_PARQUET is left as it was), on the robust collection: its rows carry each rollout's draw
(quad.sim.disturbance_draw.DRAW_COLUMNS) beside ``fell``.
"""

import sys

from quad.config import load_params
from quad.stage import run_stage
from quad.store.io import write_parquet_atomic
from quad.study.dataset import build_dataset


def main(params_path: str, rollouts_dir: str, dataset_parquet: str) -> None:
    frame = build_dataset(load_params(params_path).robust_collection(), rollouts_dir)
    write_parquet_atomic(frame, dataset_parquet)
    counts = dict(frame.group_by("split").len().iter_rows())
    print(f"robust_dataset: {frame.height} rollouts ({counts}), {int(frame['fell'].sum())} fell -> "
          f"{dataset_parquet}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(run_stage("robust_dataset", main, __doc__))
