"""DVC stage `controller_report`: walk the command grid, write the report and its metrics.

    python stages/controller_report.py PARAMS REPORT_MD METRICS_JSON
"""

import json
import sys

from quad.stage import run_stage
from quad.store.io import write_text_atomic
from quad.study.controller_report import report


def main(params_path: str, report_md: str, metrics_json: str) -> None:
    md, metrics = report(params_path)
    write_text_atomic(report_md, md + "\n")
    write_text_atomic(metrics_json, json.dumps(metrics, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("controller_report", main, __doc__))
