"""How much of the tuned Q's gain is the network's training run, measured.

    .venv/bin/python studies/training_spread.py [--params params.yaml] [--seeds 0 1 2 3 4] [--ensemble N]

With --ensemble N (default: train.ensemble), "seed" s trains an ensemble of N members with
train.seed = s * N, so the ensembles use disjoint seed sets ({0..N-1}, {N..2N-1}, ...): the spread
of the validated figures over them is how much the ensemble's tuned Q still depends on training.
The ensemble's prediction error on the test split (ensemble_test_mse) and on the validation
rollouts (composite MAE) is printed per ensemble. --ensemble 1 is the single-network study.

Needs the pipeline's data/dataset.parquet and data/grid.parquet (`make repro`). For each
train.seed it runs the train, optimise and validate stages' functions on that same dataset
(nothing is written to data/ or reports/): the seed sets the network's initial weights and
minibatch order, nothing else. Prints, per seed, the epoch training stopped at and the
validation figures of the README (nodes where the tuned Q beats manual and reference, mean
and median reduction, the paper's two commands), then their range over the seeds. With the
committed params, seed 0 is the pipeline's own run and must give reports/validation.json's
figures (training is deterministic): the script says whether it does.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path

import polars as pl

from quad.config import load_params
from quad.study.optimise import optimise
from quad.study.train import train_ensemble
from quad.study.validate import metrics, run_validation

COLUMNS = ("seed", "best epoch", "> manual", "mean %", "median %", "> reference", "mean %", "(0.7, 0) %",
           "(0, 0.2) %")


def _quiet(_line: str) -> None:
    pass


def figures(m: dict) -> list[float]:
    """The README's validation figures from a metrics dict (quad.study.validate.metrics)."""
    g, p = m["grid"], m["paper_nodes"]
    return [g["nodes_better_than_manual"], g["reduction_vs_manual_pct_mean"], g["reduction_vs_manual_pct_median"],
            g["nodes_better_than_reference"], g["reduction_vs_reference_pct_mean"],
            p["vx+0.70_vy+0.00"]["reduction_vs_manual_pct"], p["vx+0.00_vy+0.20"]["reduction_vs_manual_pct"]]


def _row(values: list) -> str:
    return "| " + " | ".join(f"{v:.1f}" if isinstance(v, float) else str(v) for v in values) + " |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--dataset", default="data/dataset.parquet")
    ap.add_argument("--grid", default="data/grid.parquet")
    ap.add_argument("--committed", default="reports/validation.json")
    ap.add_argument("--ensemble", type=int, default=0, help="members per ensemble (0: train.ensemble)")
    args = ap.parse_args()
    params = load_params(args.params)
    for path in (args.dataset, args.grid):
        if not Path(path).is_file():
            raise SystemExit(f"training_spread: {path} not found (run `make repro` first)")
    dataset, grid = pl.read_parquet(args.dataset), pl.read_parquet(args.grid)
    print(f"{len(args.seeds)} training runs on {args.dataset} ({dataset.height} rollouts), validated on "
          f"{grid.height} nodes\n")
    print("| " + " | ".join(COLUMNS) + " |")
    print("|" + "---|" * len(COLUMNS))
    rows = []
    members = args.ensemble or params.train.ensemble
    for seed in args.seeds:
        cfg = dataclasses.replace(params.train, seed=seed * members, ensemble=members)
        start = time.perf_counter()
        model, _history, train_metrics = train_ensemble(dataset, cfg, log=_quiet)
        train_s = time.perf_counter() - start
        table, _ = optimise(params, grid, model, params.optimise, log=_quiet)
        validation, _ = run_validation(params, table, model, log=_quiet)
        m = metrics(params, validation)
        values = figures(m)
        rows.append(values)
        print(_row([seed, train_metrics["best_epoch"], *values]) + f"  (members' seeds {model.seeds}; test MSE "
              f"{train_metrics.get('ensemble_test_mse', float('nan')):.3g}; validation composite MAE "
              f"{m['network']['composite_mae']:.3f}; trained in {train_s / 60:.1f} min)", flush=True)
        if seed * members == params.train.seed and Path(args.committed).is_file():
            committed = figures(json.loads(Path(args.committed).read_text()))
            same = all(math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9) for a, b in zip(values, committed, strict=True))
            print(f"  (seed {seed} is params.yaml's: {'equal to' if same else 'DIFFERENT from'} {args.committed})")
    lo = [min(col) for col in zip(*rows, strict=True)]
    hi = [max(col) for col in zip(*rows, strict=True)]
    print("\nrange over the seeds: " + ", ".join(
        f"{name} {a:.1f} .. {b:.1f}" for name, a, b in zip(COLUMNS[2:], lo, hi, strict=True)))


if __name__ == "__main__":
    main()
