"""DVC stage `collect`: simulate the missing shards in the work folder, assemble the output folder,
write the summary (deterministic) and the run report (measurements).

    python stages/collect.py PARAMS OUT_DIR WORK_ROOT SUMMARY_JSON RUN_JSON

The pipeline's modules are imported inside main, under quad.stage.signals_held, so
run_stage handles SIGINT and SIGTERM from the first moment, and what those imports start is not hit.
"""

import sys

from quad.stage import run_stage, signals_held


def main(params_path: str, out_dir: str, work_root: str, summary_json: str, run_json: str) -> None:
    with signals_held():
        import dataclasses
        import json

        from quad.config import load_params
        from quad.store.io import write_text_atomic
        from quad.study.collect import collect

    summary, run = collect(load_params(params_path), out_dir, work_root=work_root)
    write_text_atomic(summary_json, json.dumps(dataclasses.asdict(summary), indent=2) + "\n")
    write_text_atomic(run_json, json.dumps(dataclasses.asdict(run), indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("collect", main, __doc__))
