"""DVC stage `optimise`: Q per grid node through the frozen network.

    python stages/optimise.py PARAMS GRID_PARQUET ENSEMBLE_DIR OPTIMISED_Q_PARQUET METRICS_JSON
"""

import json
import sys

from quad.config import load_params
from quad.stage import run_stage
from quad.store.io import TABLE_MAX_BYTES, read_parquet_input, write_parquet_atomic, write_text_atomic
from quad.study.optimise import optimise
from quad.surrogate.ensemble import Ensemble


def main(params_path: str, grid_parquet: str, model_dir: str, optimised_parquet: str, metrics_json: str) -> None:
    params = load_params(params_path)
    grid = read_parquet_input(grid_parquet, what="grid table", max_bytes=TABLE_MAX_BYTES)
    table, metrics = optimise(params, grid, Ensemble.load(model_dir), params.optimise,
                              log=lambda line: print(line, file=sys.stderr, flush=True))
    write_parquet_atomic(table, optimised_parquet)
    write_text_atomic(metrics_json, json.dumps(metrics, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("optimise", main, __doc__))
