"""DVC stage `robust_collect`: the collection under disturbances, each rollout under its own draw.

    python stages/robust_collect.py PARAMS OUT_DIR WORK_ROOT SUMMARY_JSON RUN_JSON

As stage `collect` (Q and command ranges, duration, shards, executor of section collect; the work
folder, resume and the output folder's manifest), with robust.collect's size and seed, and every
rollout's disturbance drawn from robust.disturbances under (robust.collect.seed, rollout id)
(quad.sim.disturbance_draw). The draw is in each rollout's MCAP metadata and the index.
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

    params = load_params(params_path)
    summary, run = collect(params.robust_collection(), out_dir, work_root=work_root,
                           disturbances=params.robust.disturbances)
    write_text_atomic(summary_json, json.dumps(dataclasses.asdict(summary), indent=2) + "\n")
    write_text_atomic(run_json, json.dumps(dataclasses.asdict(run), indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("robust_collect", main, __doc__))
