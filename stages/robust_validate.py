"""DVC stage `robust_validate`: every Q method under fixed disturbance conditions, paired seeds.

    python stages/robust_validate.py PARAMS ROBUST_Q_PARQUET ROBUST_REFINED_Q_PARQUET ROBUST_OFFSET_Q_PARQUET
        OPTIMISED_Q_PARQUET REFINED_Q_PARQUET TUNED_Q_PARQUET ROBUST_TUNED_Q_PARQUET OUT_DIR REPORT_MD METRICS_JSON

quad.methods.robust_validate: the robust schedules (``robust``: robust_tune's; ``robust_refined``:
robust_refine's; ``robust_offset``: robust_offset's; ``-``: none), the nominal study's optimised
schedule and those of robust.validate.schedules (REFINED_Q_PARQUET: refined; TUNED_Q_PARQUET: the
baselines' tuners; ``-``: none), and the constant baselines, under each condition; then at the tuned
nodes the robust schedule against the robust tuners (ROBUST_TUNED_Q_PARQUET: robust_baselines'
table; ``-``: none) and the manual Q, under draws from the distribution.
"""

import json
import sys
from pathlib import Path

from quad.stage import run_stage


def main(params_path: str, robust_q: str, robust_refined_q: str, robust_offset_q: str, optimised_q: str,
         refined_q: str, tuned_q: str, robust_tuned_q: str, out_dir: str, report_md: str, metrics_json: str) -> None:
    from quad.config import load_params
    from quad.methods.robust_validate import (
        ROBUST,
        ROBUST_OFFSET,
        ROBUST_REFINED,
        comparison,
        node_report,
        node_summary,
        report,
        run_robust_validate,
        summary,
        verdict,
        verdict_table,
    )
    from quad.methods.schedules import load_schedules, read_tuned
    from quad.store.io import TABLE_MAX_BYTES, read_parquet_input, write_parquet_atomic, write_text_atomic
    from quad.store.lock import DirectoryLock
    from quad.store.q_table import QSchedule

    with DirectoryLock(out_dir, stage="robust_validate"):
        params = load_params(params_path)
        v = params.robust.validate
        robust_table = read_parquet_input(robust_q, what="robust Q table", max_bytes=TABLE_MAX_BYTES)
        schedules = {ROBUST: QSchedule(robust_table, robust_q)}
        if robust_refined_q != "-":
            schedules[ROBUST_REFINED] = QSchedule.load(robust_refined_q)
        if robust_offset_q != "-":
            schedules[ROBUST_OFFSET] = QSchedule.load(robust_offset_q)
        schedules.update(load_schedules(params, "robust.validate.schedules", v.schedules, optimised_q, refined_q,
                                        tuned_q))
        runs = run_robust_validate(params, schedules, read_tuned(robust_tuned_q),
                                   log=lambda line: print(line, file=sys.stderr, flush=True))
        out = Path(out_dir)
        write_parquet_atomic(runs, out / "runs.parquet")
        write_parquet_atomic(comparison(runs, list(schedules), list(v.baselines)), out / "comparison.parquet")
        m = summary(params, runs, list(schedules))
        nodes = node_summary(params, runs, robust_table)
        overall = verdict(params, runs, list(schedules))
        text = "\n\n".join([report(params, m, list(schedules)), verdict_table(overall), node_report(params, nodes)])
        write_text_atomic(report_md, text + "\n")
        write_text_atomic(metrics_json, json.dumps({"verdict": overall, "conditions": m, "tuned_nodes": nodes},
                                                   indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("robust_validate", main, __doc__))
