"""DVC stage `dataset`: error norms of every rollout, from its MCAP log, with the split.

    python stages/dataset.py PARAMS ROLLOUTS_DIR DATASET_PARQUET
"""

import sys

from quad.config import load_params
from quad.pipeline.dataset import build_dataset
from quad.pipeline.io import write_parquet_atomic
from quad.pipeline.stage import run_stage


def main(params_path: str, rollouts_dir: str, dataset_parquet: str) -> None:
    frame = build_dataset(load_params(params_path), rollouts_dir)
    write_parquet_atomic(frame, dataset_parquet)
    counts = dict(frame.group_by("split").len().iter_rows())
    print(f"dataset: {frame.height} rollouts ({counts}), {int(frame['fell'].sum())} fell -> {dataset_parquet}",
          file=sys.stderr)


if __name__ == "__main__":
    sys.exit(run_stage("dataset", main, __doc__))
