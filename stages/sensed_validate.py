"""DVC stage `sensed_validate`: the schedule to deploy and the baselines under truth and under the
state estimator, on paired seeds (robust.validate's commands and conditions, the tuned nodes, a
latency sweep).

    python stages/sensed_validate.py PARAMS ROBUST_OFFSET_Q_PARQUET ADAPTIVE_Q_PARQUET OUT_DIR REPORT_MD METRICS_JSON
        LATENCY_CSV

ADAPTIVE_Q_PARQUET: adaptive_tune's Q over (command, load), run as the method ``adaptive`` on the
online load estimate (``-``: none).

quad.methods.sensed_validate: OUT_DIR/runs.parquet (one row per rollout), the report, the metrics and
the latency plot's rows (latency_ms, method, falls, rollouts, composite).
"""

import json
import sys
from pathlib import Path

from quad.stage import run_stage


def main(params_path: str, robust_offset_q: str, adaptive_q: str, out_dir: str, report_md: str, metrics_json: str,
         latency_csv: str) -> None:
    from quad.config import load_params
    from quad.methods.sensed_validate import latency_plot, report, run_sensed_validate, summary, verdict
    from quad.store.io import write_parquet_atomic, write_text_atomic
    from quad.store.load_q_table import LoadQSchedule
    from quad.store.lock import DirectoryLock
    from quad.store.q_table import QSchedule

    with DirectoryLock(out_dir, stage="sensed_validate"):
        params = load_params(params_path)
        schedule = QSchedule.load(robust_offset_q)
        load_schedule = None if adaptive_q == "-" else LoadQSchedule.load(adaptive_q)
        runs = run_sensed_validate(params, schedule, load_schedule,
                                   log=lambda line: print(line, file=sys.stderr, flush=True))
        write_parquet_atomic(runs, Path(out_dir) / "runs.parquet")
        m = summary(params, runs)
        overall = verdict(params, m)
        write_text_atomic(report_md, report(params, m, overall) + "\n")
        write_text_atomic(metrics_json, json.dumps({"verdict": overall, **m}, indent=2) + "\n")
        write_text_atomic(latency_csv, latency_plot(m).write_csv())


if __name__ == "__main__":
    sys.exit(run_stage("sensed_validate", main, __doc__))
