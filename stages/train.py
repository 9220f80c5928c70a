"""DVC stage `train`: the surrogate network, its metrics and loss curves.

    python stages/train.py PARAMS DATASET_PARQUET MODEL_NPZ ENSEMBLE_DIR METRICS_JSON LOSS_CSV

MODEL_NPZ is member 0 (the single network, seed train.seed); ENSEMBLE_DIR holds every member.
"""

import json
import sys

import polars as pl

from quad.config import load_params
from quad.stage import run_stage
from quad.store.io import DATA_MAX_BYTES, read_parquet_input, write_text_atomic
from quad.store.lock import DirectoryLock
from quad.study.train import train_ensemble


def main(params_path: str, dataset_parquet: str, model_npz: str, ensemble_dir: str, metrics_json: str,
         loss_csv: str) -> None:
    with DirectoryLock(ensemble_dir, stage="train"):    # one owner of ensemble_dir for the run (quad.store.lock)
        cfg = load_params(params_path).train
        ensemble, history, metrics = train_ensemble(read_parquet_input(dataset_parquet, what="dataset",
                                                                       max_bytes=DATA_MAX_BYTES), cfg,
                                                    log=lambda line: print(line, file=sys.stderr, flush=True))
        ensemble.member(0).save(model_npz)
        ensemble.save(ensemble_dir)
        write_text_atomic(metrics_json, json.dumps(metrics, indent=2) + "\n")
        write_text_atomic(loss_csv, pl.DataFrame(history).write_csv())


if __name__ == "__main__":
    sys.exit(run_stage("train", main, __doc__))
