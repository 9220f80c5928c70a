"""DVC stage `robust_offset`: the robust schedule times one log-Q offset tuned in simulation.

    python stages/robust_offset.py PARAMS ROBUST_Q_PARQUET ROBUST_OFFSET_Q_PARQUET METRICS_JSON

quad.study.robust_offset: CMA-ES over one log-Q offset (12 numbers, the same at every command) on the
robust schedule (ROBUST_Q_PARQUET, robust_tune's), each candidate simulated under every condition of
robust.validate at the commands of robust.offset, the worst condition's composite against the manual
Q. ROBUST_OFFSET_Q_PARQUET is robust_tune's table with every node's Q times the offset's factor
(``quad sim --q-schedule``). Its journal (data/.robust_offset-work/, one file per fingerprint of the
params, the code and the robust schedule) lets an interrupted run resume, and is removed when the
stage ends; the folder is locked for the run (a second run is refused at once, naming the first).
"""

import sys

from quad.stage import run_stage

WORK_DIR = "data/.robust_offset-work"


def main(params_path: str, robust_q: str, robust_offset_q: str, metrics_json: str) -> None:
    import json

    from quad.config import load_params
    from quad.store.io import write_parquet_atomic, write_text_atomic
    from quad.store.q_table import read_q_table
    from quad.study.journal import journal_in, work_folder
    from quad.study.robust_offset import fingerprint, offset_table, tune_offset

    log = lambda line: print(line, file=sys.stderr, flush=True)  # noqa: E731
    with work_folder(WORK_DIR, stage="robust_offset", log=log) as work:
        params = load_params(params_path)
        journal = journal_in(work, fingerprint(params, robust_q), log, "robust_offset")
        robust_table = read_q_table(robust_q)
        delta, metrics = tune_offset(params, robust_table, journal=journal, log=log)
        write_parquet_atomic(offset_table(robust_table, delta), robust_offset_q)
        write_text_atomic(metrics_json, json.dumps(metrics, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("robust_offset", main, __doc__))
