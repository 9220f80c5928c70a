"""DVC stage `controller_report`: walk the command grid, write the report and its metrics.

    python stages/controller_report.py PARAMS REPORT_MD METRICS_JSON
"""

import json
import sys
from pathlib import Path

from quad.pipeline.controller_report import report


def main(params_path: str, report_md: str, metrics_json: str) -> None:
    md, metrics = report(params_path)
    for path, text in ((report_md, md), (metrics_json, json.dumps(metrics, indent=2))):
        tmp = Path(path).with_suffix(Path(path).suffix + ".tmp")
        tmp.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(text + "\n")
        tmp.replace(path)


if __name__ == "__main__":
    main(*sys.argv[1:])
