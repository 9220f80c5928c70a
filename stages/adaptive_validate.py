"""DVC stage `adaptive_validate`: the online load estimate, and Q / model / both / neither adapting to it.

    python stages/adaptive_validate.py PARAMS ROBUST_Q_PARQUET ROBUST_REFINED_Q_PARQUET ADAPTIVE_Q_PARQUET
        OUT_DIR REPORT_MD METRICS_JSON

quad.methods.adaptive_validate: the estimate after a step in load; the fixed robust schedules
(``robust``: ROBUST_Q_PARQUET, in the pipeline robust_offset's; ``robust_refined``: robust_refine's)
with and without the MPC's mass following the estimate, against
the adaptive schedule (adaptive_tune's) with and without it, at each payload level; the payload
step and removal while walking a command profile. OUT_DIR gets step.parquet and runs.parquet.
"""

import json
import sys
from pathlib import Path

from quad.stage import run_stage


def main(params_path: str, robust_q: str, robust_refined_q: str, adaptive_q: str, out_dir: str, report_md: str,
         metrics_json: str) -> None:
    from quad.config import load_params
    from quad.methods.adaptive_validate import report, run_adaptive_validate, summary
    from quad.store.io import write_parquet_atomic, write_text_atomic
    from quad.store.load_q_table import LoadQSchedule
    from quad.store.lock import DirectoryLock
    from quad.store.q_table import QSchedule

    with DirectoryLock(out_dir, stage="adaptive_validate"):
        params = load_params(params_path)
        fixed = {"robust": QSchedule.load(robust_q), "robust_refined": QSchedule.load(robust_refined_q)}
        step, runs, cases = run_adaptive_validate(params, fixed, LoadQSchedule.load(adaptive_q),
                                                  log=lambda line: print(line, file=sys.stderr, flush=True))
        out = Path(out_dir)
        write_parquet_atomic(step, out / "step.parquet")
        write_parquet_atomic(runs, out / "runs.parquet")
        m = summary(params, step, runs, cases)
        write_text_atomic(report_md, report(params, m))
        write_text_atomic(metrics_json, json.dumps(m, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("adaptive_validate", main, __doc__))
