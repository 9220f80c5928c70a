"""DVC stage `refine`: model-based refinement of the surrogate; the refined schedule, its rollouts, the budget.

    python stages/refine.py PARAMS DATASET_PARQUET GRID_PARQUET ENSEMBLE_DIR OPTIMISED_Q_PARQUET OUT_DIR
        REFINED_Q_PARQUET METRICS_JSON CURVES_CSV
"""

import json
import sys
from pathlib import Path

import polars as pl

from quad.config import load_params
from quad.methods.baselines import mean_curves, nodes_for
from quad.methods.refine import tuner_curves
from quad.methods.refine_rollouts import fingerprint, run_refine
from quad.stage import run_stage
from quad.store.io import (
    DATA_MAX_BYTES,
    TABLE_MAX_BYTES,
    read_parquet_input,
    write_parquet_atomic,
    write_text_atomic,
)
from quad.store.lock import DirectoryLock
from quad.store.q_table import read_q_table
from quad.surrogate.ensemble import Ensemble


def main(params_path: str, dataset_parquet: str, grid_parquet: str, ensemble_dir: str, optimised_parquet: str,
         out_dir: str, refined_parquet: str, metrics_json: str, curves_csv: str) -> None:
    with DirectoryLock(out_dir, stage="refine"):    # one owner of out_dir for the run (quad.store.lock)
        params = load_params(params_path)
        grid = read_parquet_input(grid_parquet, what="grid table", max_bytes=TABLE_MAX_BYTES)
        trained = Ensemble.load(ensemble_dir)
        optimised = read_q_table(optimised_parquet, grid_index=True)
        dataset = read_parquet_input(dataset_parquet, what="dataset", max_bytes=DATA_MAX_BYTES)
        result = run_refine(params, dataset, grid, trained, optimised, out_dir,
                            fingerprint_of=fingerprint(params, dataset_parquet, grid_parquet, optimised_parquet,
                                                       *sorted(Path(ensemble_dir).glob("member-*.npz"))),
                            log=lambda line: print(line, file=sys.stderr, flush=True))
        out = Path(out_dir)
        curves = tuner_curves(result, nodes_for(params), grid.height)
        write_parquet_atomic(result.evaluations, out / "evaluations.parquet")
        write_parquet_atomic(curves, out / "curves.parquet")
        write_parquet_atomic(result.schedule, refined_parquet)
        per_round = result.curves.group_by("round").agg(pl.col("best_so_far").mean()).sort("round")
        metrics = {"objective": params.refine.objective, "rollouts_collection": params.collect.rollouts,
                   "rollouts_refinement": result.rollouts, "rollouts_total": params.collect.rollouts + result.rollouts,
                   "best_seen_mean_per_round": per_round["best_so_far"].to_list(),
                   "falls": int(result.evaluations["fell"].sum()),
                   "pred_composite_refined_mean": float(result.schedule["pred_e_composite"].mean())}
        write_text_atomic(metrics_json, json.dumps(metrics, indent=2) + "\n")
        write_text_atomic(curves_csv, mean_curves(curves).write_csv())


if __name__ == "__main__":
    sys.exit(run_stage("refine", main, __doc__))
