"""DVC stage `robust_tune`: Q per grid node under the disturbance distribution, through the robust surrogate.

    python stages/robust_tune.py PARAMS MODEL_NPZ ROBUST_Q_PARQUET METRICS_JSON

quad.study.robust_tune: robust.tune.objective (chance constraint on P(fall), or CVaR) with the
guards on single norms against the manual Q. ROBUST_Q_PARQUET is a Q schedule
(``quad sim --q-schedule``).
"""

import sys

from quad.stage import run_stage


def main(params_path: str, model_npz: str, robust_q: str, metrics_json: str) -> None:
    import json

    from quad.config import load_params
    from quad.store.io import write_parquet_atomic, write_text_atomic
    from quad.study.robust_tune import robust_tune
    from quad.surrogate.robust_model import RobustSurrogate, nominal_foot_friction

    params = load_params(params_path)
    table, metrics = robust_tune(params, RobustSurrogate.load(model_npz), nominal_foot_friction(params),
                                 log=lambda line: print(line, file=sys.stderr, flush=True))
    write_parquet_atomic(table, robust_q)
    write_text_atomic(metrics_json, json.dumps(metrics, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("robust_tune", main, __doc__))
