"""DVC stage `adaptive_tune`: a Q schedule over (command, load).

    python stages/adaptive_tune.py PARAMS ROBUST_Q_PARQUET MODEL_NPZ ADAPTIVE_Q_PARQUET METRICS_JSON

adaptive.tune.method ``simulation`` (quad.study.adaptive_offsets): the fixed robust schedule
(ROBUST_Q_PARQUET; in the pipeline robust_offset's, the one to deploy) times one log-Q offset per
level of adaptive.tune.loads_kg, tuned by CMA-ES in
simulation; its journal (data/.adaptive_tune-work/, one file per fingerprint of the params, the code
and the robust schedule) lets an interrupted run resume, and is removed when the stage ends; the
folder is locked for the run (a second run is refused at once, naming the first).
``surrogate`` (quad.study.adaptive_tune): robust_tune's problem at each level through the robust
surrogate (MODEL_NPZ). ADAPTIVE_Q_PARQUET (node_vx, node_vy, load_kg, q_*) is a Q schedule over
(command, load): ``quad sim --q-schedule`` interpolates it at the command and the online load estimate.
"""

import sys

from quad.stage import run_stage

WORK_DIR = "data/.adaptive_tune-work"


def main(params_path: str, robust_q: str, model_npz: str, adaptive_q: str, metrics_json: str) -> None:
    import json

    from quad.config import load_params
    from quad.store.io import write_parquet_atomic, write_text_atomic
    from quad.study.journal import journal_in, work_folder

    log = lambda line: print(line, file=sys.stderr, flush=True)  # noqa: E731
    with work_folder(WORK_DIR, stage="adaptive_tune", log=log) as work:
        params = load_params(params_path)
        if params.adaptive.tune.method == "simulation":
            from quad.store.q_table import read_q_table
            from quad.study.adaptive_offsets import fingerprint, offset_table, tune_offsets

            journal = journal_in(work, fingerprint(params, robust_q), log, "adaptive_tune")
            robust_table = read_q_table(robust_q)
            deltas, metrics = tune_offsets(params, robust_table, journal=journal, log=log)
            table = offset_table(robust_table, deltas)
            metrics = {"method": "simulation", "levels": metrics}
        else:
            from quad.study.adaptive_tune import adaptive_tune
            from quad.surrogate.robust_model import RobustSurrogate, nominal_foot_friction

            table, metrics = adaptive_tune(params, RobustSurrogate.load(model_npz), nominal_foot_friction(params),
                                           log=log)
        write_parquet_atomic(table, adaptive_q)
        write_text_atomic(metrics_json, json.dumps(metrics, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("adaptive_tune", main, __doc__))
