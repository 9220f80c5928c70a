"""DVC stage `dataset`: error norms of every rollout, from its MCAP log, with the split.

    python stages/dataset.py PARAMS ROLLOUTS_DIR DATASET_PARQUET

ROLLOUTS_DIR must prove itself first (quad.study.dataset): its manifest, every file's sha256,
and the index against each shard's own metadata. A mismatch is one line naming the file, or the
index row and column, exit status 2, and DATASET_PARQUET is left as it was.
"""

import sys

from quad.config import load_params
from quad.stage import run_stage
from quad.store.io import write_parquet_atomic
from quad.study.dataset import build_dataset


def main(params_path: str, rollouts_dir: str, dataset_parquet: str) -> None:
    frame = build_dataset(load_params(params_path), rollouts_dir)
    write_parquet_atomic(frame, dataset_parquet)
    counts = dict(frame.group_by("split").len().iter_rows())
    print(f"dataset: {frame.height} rollouts ({counts}), {int(frame['fell'].sum())} fell -> {dataset_parquet}",
          file=sys.stderr)


if __name__ == "__main__":
    sys.exit(run_stage("dataset", main, __doc__))
