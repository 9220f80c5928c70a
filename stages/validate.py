"""DVC stage `validate`: optimised Q against the baselines in simulation; report, figures, metrics, recordings.

    python stages/validate.py PARAMS OPTIMISED_Q_PARQUET ENSEMBLE_DIR TUNED_Q_PARQUET CURVES_PARQUET OUT_DIR
        REPORT_MD METRICS_JSON FIGURE_DIR REDUCTIONS_CSV REFINED_Q_PARQUET REFINE_CURVES_PARQUET

REFINED_Q_PARQUET, REFINE_CURVES_PARQUET: the refine stage's schedule and curves (method ``refined``);
``-`` for both: no refined method.
"""

import json
import os
import sys
from pathlib import Path

import polars as pl

from quad.config import load_params
from quad.methods.baselines import plot_curves
from quad.recording.mcap_log import from_result
from quad.recording.rerun_log import write_rrd
from quad.stage import run_stage
from quad.store.io import TABLE_MAX_BYTES, read_parquet_input, write_parquet_atomic, write_text_atomic
from quad.store.lock import DirectoryLock
from quad.store.q_table import read_q_table, read_table
from quad.study.grid import plot_heatmap
from quad.study.validate import (
    FIGURE_GROUPS,
    OPTIMISED,
    REFINED,
    improvement_frame,
    metrics,
    paper_node_commands,
    run_validation,
)
from quad.study.validate_report import plot_errors, report
from quad.surrogate.ensemble import Ensemble


def main(params_path: str, optimised_parquet: str, model_dir: str, tuned_parquet: str, curves_parquet: str,
         out_dir: str, report_md: str, metrics_json: str, figure_dir: str, reductions_csv: str, refined_parquet: str,
         refine_curves_parquet: str) -> None:
    with DirectoryLock(out_dir, stage="validate"):    # one owner of out_dir for the run (quad.store.lock)
        params = load_params(params_path)
        optimised = read_q_table(optimised_parquet, grid_index=True)
        tuned = read_table(tuned_parquet, "the baselines' tuned Q table")
        curves = read_parquet_input(curves_parquet, what="the baselines' curves", max_bytes=TABLE_MAX_BYTES)
        refined = None if refined_parquet == "-" else read_table(refined_parquet, "refined Q schedule")
        if refine_curves_parquet != "-":
            curves = pl.concat([curves, read_parquet_input(refine_curves_parquet, what="the refine stage's curves",
                                                           max_bytes=TABLE_MAX_BYTES)])
        table, kept = run_validation(params, optimised, Ensemble.load(model_dir), tuned=tuned, refined=refined,
                                     log=lambda line: print(line, file=sys.stderr, flush=True))
        out, figs = Path(out_dir), Path(figure_dir)
        out.mkdir(parents=True, exist_ok=True)
        figs.mkdir(parents=True, exist_ok=True)
        write_parquet_atomic(table, out / "nodes.parquet")
        rollouts = {OPTIMISED: params.collect.rollouts, **{b: 0 for b in params.validate.baselines}}
        for name in tuned["tuner"].unique(maintain_order=True).to_list():
            used = int(tuned.filter(pl.col("tuner") == name)["rollouts_used"].sum())
            rollouts[name] = params.collect.rollouts + used if name == "dataset_best" else used
        if refined is not None:
            rollouts[REFINED] = params.collect.rollouts + params.refine.rounds * params.refine.per_node * refined.height
        m = metrics(params, table, rollouts=rollouts)
        figures: dict[str, str] = {}
        rel = Path(os.path.relpath(figs, Path(report_md).parent))
        methods = (OPTIMISED, *params.validate.baselines)
        for command in paper_node_commands(params):
            key = f"vx{command[0]:+.2f}_vy{command[1]:+.2f}"
            for title, names, unit in FIGURE_GROUPS:
                name = f"{key}_{title.lower().replace(' ', '_')}.png"
                plot_errors(kept, command, methods, (title, names, unit), figs / name)
                figures[f"{key}/{title}"] = str(rel / name)
            for o in kept:
                if o.run.command == command:
                    meta = {"method": o.run.method, "q": list(o.run.q), "command": list(command), "fell": o.fell}
                    log = from_result(o.result, every_ticks=params.recording.single_run_every_ticks, meta=meta)
                    write_rrd(log, out / f"{key}_{o.run.method}.rrd",
                              recording_id=f"quad-validate-{key}-{o.run.method}", tick_s=params.sim.control_tick_s)
        for name in params.validate.baselines:
            png = f"improvement_vs_{name}.png"
            plot_heatmap(improvement_frame(table, name, optimised), "reduction_pct", str(figs / png),
                         title=f"Composite reduction of optimised Q against {name} (%)", label="reduction (%)",
                         cmap="RdBu", symmetric=True)
            figures[f"improvement/{name}"] = str(rel / png)
        if curves.height:
            at = table.filter(~pl.col("paper_node") & (pl.col("method") == OPTIMISED))
            at = at.join(tuned.select("node_vx", "node_vy").unique(), on=["node_vx", "node_vy"], how="inner")
            plot_curves(curves, figs / "best_so_far.png", network_rollouts=params.collect.rollouts,
                        network_composite=float(at["e_composite"].mean()) if at.height else None)
            figures["curves"] = str(rel / "best_so_far.png")
        parts = [improvement_frame(table, b, optimised).with_columns(pl.lit(b).alias("against"))
                 for b in params.validate.baselines]
        write_text_atomic(reductions_csv, pl.concat(parts).select("node_vx", "node_vy", "against", "reduction_pct",
                                                                  "lo", "hi").write_csv())
        write_text_atomic(report_md, report(params, table, m, figures) + "\n")
        write_text_atomic(metrics_json, json.dumps(m, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(run_stage("validate", main, __doc__))
