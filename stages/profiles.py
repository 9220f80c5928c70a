"""DVC stage `profiles`: the Q schedules against the baselines under command profiles.

    python stages/profiles.py PARAMS OPTIMISED_Q_PARQUET OUT_DIR REPORT_MD METRICS_JSON FIGURE_DIR
        REFINED_Q_PARQUET TUNED_Q_PARQUET

REFINED_Q_PARQUET: the refine stage's schedule (method ``refined``); TUNED_Q_PARQUET: the baselines
stage's tuned Q (a schedule per tuner named in profiles.schedules); ``-``: none (its methods left out).
"""

import json
import os
import sys
from pathlib import Path

from quad.config import load_params
from quad.methods.profiles import comparison, metrics, plot_velocity, profile_cases, report, run_profiles
from quad.methods.schedules import load_schedules
from quad.stage import run_stage
from quad.store.io import write_parquet_atomic, write_text_atomic
from quad.store.lock import DirectoryLock


def main(params_path: str, optimised_parquet: str, out_dir: str, report_md: str, metrics_json: str,
         figure_dir: str, refined_q_parquet: str, tuned_q_parquet: str) -> None:
    with DirectoryLock(out_dir, stage="profiles"):    # one owner of out_dir for the run (quad.store.lock)
        params = load_params(params_path)
        log = lambda line: print(line, file=sys.stderr, flush=True)  # noqa: E731
        schedules = load_schedules(params, "profiles.schedules", params.profiles.schedules, optimised_parquet,
                                   refined_q_parquet, tuned_q_parquet)
        runs, traced = run_profiles(params, schedules, log=log)
        out, figs = Path(out_dir), Path(figure_dir)
        figs.mkdir(parents=True, exist_ok=True)
        write_parquet_atomic(runs, out / "runs.parquet")
        cmp = comparison(runs, list(schedules), list(params.profiles.baselines))
        write_parquet_atomic(cmp, out / "comparison.parquet")
        rel = Path(os.path.relpath(figs, Path(report_md).parent))
        figures = {}
        for case in profile_cases(params):
            plot_velocity(traced, case.label, figs / case.figure)
            figures[case.label] = str(rel / case.figure)
        write_text_atomic(report_md, report(params, cmp, figures) + "\n")
        write_text_atomic(metrics_json, json.dumps(metrics(cmp), indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("profiles", main, __doc__))
