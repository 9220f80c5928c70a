"""DVC stage `robust_train`: the robust surrogate, (Q, command, disturbance) -> norms and P(fall).

    python stages/robust_train.py PARAMS DATASET_PARQUET MODEL_NPZ METRICS_JSON LOSS_CSV

quad.study.robust_train: the norms' loss over the rollouts that walked, the fall head's
cross-entropy over all; the network and schedule of section train (seed train.seed).
"""

import sys

from quad.stage import run_stage


def main(params_path: str, dataset_parquet: str, model_npz: str, metrics_json: str, loss_csv: str) -> None:
    import json

    import polars as pl

    from quad.config import load_params
    from quad.store.io import DATA_MAX_BYTES, read_parquet_input, write_text_atomic
    from quad.study.robust_train import train_robust
    from quad.surrogate.robust_model import nominal_foot_friction

    params = load_params(params_path)
    frame = read_parquet_input(dataset_parquet, what="robust dataset", max_bytes=DATA_MAX_BYTES)
    model, history, metrics = train_robust(frame, params.train, fall_weight=params.robust.train.fall_weight,
                                           nominal_friction=nominal_foot_friction(params),
                                           log=lambda line: print(line, file=sys.stderr, flush=True))
    model.save(model_npz)
    write_text_atomic(metrics_json, json.dumps(metrics, indent=2) + "\n")
    write_text_atomic(loss_csv, pl.DataFrame(history).write_csv())


if __name__ == "__main__":
    sys.exit(run_stage("robust_train", main, __doc__))
