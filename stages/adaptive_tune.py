"""DVC stage `adaptive_tune`: a Q schedule over (command, load) through the robust surrogate.

    python stages/adaptive_tune.py PARAMS MODEL_NPZ ADAPTIVE_Q_PARQUET METRICS_JSON

quad.study.adaptive_tune: robust_tune's problem at each level of adaptive.tune.loads_kg.
ADAPTIVE_Q_PARQUET (node_vx, node_vy, load_kg, q_*) is a Q schedule over (command, load):
``quad sim --q-schedule`` interpolates it at the command and the online load estimate.
"""

import sys

from quad.stage import run_stage


def main(params_path: str, model_npz: str, adaptive_q: str, metrics_json: str) -> None:
    import json

    from quad.config import load_params
    from quad.store.io import write_parquet_atomic, write_text_atomic
    from quad.study.adaptive_tune import adaptive_tune
    from quad.surrogate.robust_model import RobustSurrogate, nominal_foot_friction

    params = load_params(params_path)
    table, metrics = adaptive_tune(params, RobustSurrogate.load(model_npz), nominal_foot_friction(params),
                                   log=lambda line: print(line, file=sys.stderr, flush=True))
    write_parquet_atomic(table, adaptive_q)
    write_text_atomic(metrics_json, json.dumps(metrics, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("adaptive_tune", main, __doc__))
