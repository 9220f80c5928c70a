"""DVC stage `robustness`: the Q schedules against the baselines under payloads, friction and pushes.

    python stages/robustness.py PARAMS OPTIMISED_Q_PARQUET OUT_DIR REPORT_MD METRICS_JSON FIGURE_PNG
        REFINED_Q_PARQUET TUNED_Q_PARQUET

REFINED_Q_PARQUET: the refine stage's schedule (method ``refined``); TUNED_Q_PARQUET: the baselines
stage's tuned Q (a schedule per tuner named in robustness.schedules); ``-``: none (its methods left out).
"""

import json
import os
import sys
from pathlib import Path

from quad.config import load_params
from quad.methods.robustness import comparison, metrics, plot, report, run_robustness
from quad.methods.schedules import load_schedules
from quad.stage import run_stage
from quad.store.io import write_parquet_atomic, write_text_atomic
from quad.store.lock import DirectoryLock


def main(params_path: str, optimised_parquet: str, out_dir: str, report_md: str, metrics_json: str,
         figure_png: str, refined_q_parquet: str, tuned_q_parquet: str) -> None:
    with DirectoryLock(out_dir, stage="robustness"):    # one owner of out_dir for the run (quad.store.lock)
        params = load_params(params_path)
        log = lambda line: print(line, file=sys.stderr, flush=True)  # noqa: E731
        schedules = load_schedules(params, "robustness.schedules", params.robustness.schedules, optimised_parquet,
                                   refined_q_parquet, tuned_q_parquet)
        runs = run_robustness(params, schedules, log=log)
        out = Path(out_dir)
        write_parquet_atomic(runs, out / "runs.parquet")
        cmp = comparison(runs, list(schedules), list(params.robustness.baselines))
        write_parquet_atomic(cmp, out / "comparison.parquet")
        m = metrics(params, runs, list(schedules))
        Path(figure_png).parent.mkdir(parents=True, exist_ok=True)
        plot(params, runs, figure_png)
        rel = os.path.relpath(figure_png, Path(report_md).parent)
        write_text_atomic(report_md, report(params, cmp, m, rel) + "\n")
        write_text_atomic(metrics_json, json.dumps(m, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("robustness", main, __doc__))
