"""DVC stage `baselines`: equal-budget tuners of Q at the nodes' exact commands; table, curves, evaluations.

    python stages/baselines.py PARAMS GRID_PARQUET OUT_DIR CURVES_CSV
"""

import sys
from pathlib import Path

from quad.config import load_params
from quad.methods.baselines import mean_curves, run_baselines
from quad.stage import run_stage
from quad.store.io import TABLE_MAX_BYTES, read_parquet_input, write_parquet_atomic, write_text_atomic
from quad.store.lock import DirectoryLock


def main(params_path: str, grid_parquet: str, out_dir: str, curves_csv: str) -> None:
    with DirectoryLock(out_dir, stage="baselines"):    # one owner of out_dir for the run (quad.store.lock)
        params = load_params(params_path)
        grid = read_parquet_input(grid_parquet, what="grid table", max_bytes=TABLE_MAX_BYTES)
        table, curves = run_baselines(params, grid, out_dir, log=lambda line: print(line, file=sys.stderr, flush=True))
        out = Path(out_dir)
        write_parquet_atomic(table, out / "tuned_q.parquet")
        write_parquet_atomic(curves, out / "curves.parquet")
        write_text_atomic(curves_csv, mean_curves(curves).write_csv())


if __name__ == "__main__":
    sys.exit(run_stage("baselines", main, __doc__))
