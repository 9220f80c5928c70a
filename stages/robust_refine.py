"""DVC stage `robust_refine`: simulate around the robust schedule under draws, warm-start the surrogate, re-tune.

    python stages/robust_refine.py PARAMS DATASET_PARQUET MODEL_NPZ ROBUST_Q_PARQUET OUT_DIR
        REFINED_Q_PARQUET REFINED_MODEL_NPZ METRICS_JSON

quad.methods.robust_refine. REFINED_Q_PARQUET is a Q schedule (``quad sim --q-schedule``); with
robust.refine.rounds 0 it is ROBUST_Q_PARQUET's schedule.
"""

import json
import sys

from quad.stage import run_stage


def main(params_path: str, dataset_parquet: str, model_npz: str, robust_q: str, out_dir: str, refined_q: str,
         refined_model: str, metrics_json: str) -> None:
    from quad.config import load_params
    from quad.methods.robust_refine import fingerprint, run_robust_refine
    from quad.store.io import (
        DATA_MAX_BYTES,
        TABLE_MAX_BYTES,
        read_parquet_input,
        write_parquet_atomic,
        write_text_atomic,
    )
    from quad.store.lock import DirectoryLock
    from quad.surrogate.robust_model import RobustSurrogate, nominal_foot_friction

    with DirectoryLock(out_dir, stage="robust_refine"):
        params = load_params(params_path)
        dataset = read_parquet_input(dataset_parquet, what="robust dataset", max_bytes=DATA_MAX_BYTES)
        table = read_parquet_input(robust_q, what="robust Q table", max_bytes=TABLE_MAX_BYTES)
        refined, model, metrics = run_robust_refine(
            params, dataset, RobustSurrogate.load(model_npz), table, out_dir,
            nominal_friction=nominal_foot_friction(params),
            fingerprint_of=fingerprint(params, dataset_parquet, model_npz, robust_q),
            log=lambda line: print(line, file=sys.stderr, flush=True))
        write_parquet_atomic(refined, refined_q)
        model.save(refined_model)
        write_text_atomic(metrics_json, json.dumps(metrics, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("robust_refine", main, __doc__))
