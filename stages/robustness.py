"""DVC stage `robustness`: the tuned Q against the baselines under payloads, friction and pushes.

    python stages/robustness.py PARAMS OPTIMISED_Q_PARQUET OUT_DIR REPORT_MD METRICS_JSON FIGURE_PNG
"""

import json
import os
import sys
from pathlib import Path

from quad.config import load_params
from quad.pipeline.io import write_parquet_atomic, write_text_atomic
from quad.pipeline.lock import DirectoryLock
from quad.pipeline.q_table import read_q_table
from quad.pipeline.robustness import comparison, metrics, plot, report, run_robustness
from quad.pipeline.stage import run_stage


def main(params_path: str, optimised_parquet: str, out_dir: str, report_md: str, metrics_json: str,
         figure_png: str) -> None:
    with DirectoryLock(out_dir, stage="robustness"):    # one owner of out_dir for the run (quad.pipeline.lock)
        params = load_params(params_path)
        optimised = read_q_table(optimised_parquet)
        runs = run_robustness(params, optimised, log=lambda line: print(line, file=sys.stderr, flush=True))
        out = Path(out_dir)
        write_parquet_atomic(runs, out / "runs.parquet")
        cmp = comparison(params, runs)
        write_parquet_atomic(cmp, out / "comparison.parquet")
        m = metrics(params, runs)
        Path(figure_png).parent.mkdir(parents=True, exist_ok=True)
        plot(params, runs, figure_png)
        rel = os.path.relpath(figure_png, Path(report_md).parent)
        write_text_atomic(report_md, report(params, cmp, m, rel) + "\n")
        write_text_atomic(metrics_json, json.dumps(m, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("robustness", main, __doc__))
