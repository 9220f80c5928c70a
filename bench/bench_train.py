"""What the ensemble costs the train stage, measured in one run on this machine.

    .venv/bin/python bench/bench_train.py [--params params.yaml] [--dataset data/dataset.parquet]
                                          [--sequential] [--max-epochs N]

Trains, on the pipeline's dataset with params.yaml's train section:

1. the single network (member 0 alone, in this process, train.threads torch threads): what the
   train stage cost before the ensemble;
2. the ensemble as the stage trains it (quad.study.train.train_ensemble: members
   min(threads, ensemble) at a time in spawned processes);
3. with --sequential, the ensemble one member after another in this process at train.threads
   threads (the stage's way before members ran in processes).

Prints each wall time, the epochs trained, and what the ensemble adds to the single network (the
"claim under test" issue: at most 6 min). --max-epochs caps every member's epochs (a quick look; the
figures of the README are from the default, early stopping included). Needs data/dataset.parquet
(`make repro`).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import polars as pl

from quad.config import load_params
from quad.study.train import train, train_ensemble


def _quiet(_line: str) -> None:
    pass


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--dataset", default="data/dataset.parquet")
    ap.add_argument("--sequential", action="store_true")
    ap.add_argument("--max-epochs", type=int, default=0, help="cap on each member's epochs (0: train.max_epochs)")
    args = ap.parse_args()
    if not Path(args.dataset).is_file():
        raise SystemExit(f"bench_train: {args.dataset} not found (run `make repro` first)")
    cfg = load_params(args.params).train
    if args.max_epochs:
        cfg = dataclasses.replace(cfg, max_epochs=args.max_epochs)
    frame = pl.read_parquet(args.dataset)
    print(f"train: {cfg.ensemble} members, {cfg.threads} threads, {frame.height} rollouts, "
          f"max {cfg.max_epochs} epochs, patience {cfg.patience}\n")
    print("| run | wall | epochs | s per epoch and process |")
    print("|---|---:|---:|---:|")

    start = time.perf_counter()
    _, _, single = train(frame, cfg, log=_quiet)
    single_s = time.perf_counter() - start
    print(f"| single network (member 0, {cfg.threads} threads) | {single_s / 60:.1f} min | {single['epochs']} | "
          f"{single_s / single['epochs']:.3f} |", flush=True)

    start = time.perf_counter()
    _, _, metrics = train_ensemble(frame, cfg, log=_quiet)
    ensemble_s = time.perf_counter() - start
    # a member stops patience epochs after its best one, or at max_epochs
    epochs = single["epochs"] + sum(min(m["best_epoch"] + cfg.patience, cfg.max_epochs)
                                    for m in metrics["members"][1:])
    at_once = min(cfg.threads, cfg.ensemble)
    print(f"| ensemble, {at_once} at a time ({max(1, cfg.threads // at_once)} thread each) | "
          f"{ensemble_s / 60:.1f} min | ~{epochs} | {ensemble_s * at_once / epochs:.3f} |", flush=True)

    if args.sequential:
        start = time.perf_counter()
        for k in range(cfg.ensemble):
            train(frame, dataclasses.replace(cfg, seed=cfg.seed + k), log=_quiet)
        sequential_s = time.perf_counter() - start
        print(f"| ensemble, one after another ({cfg.threads} threads) | {sequential_s / 60:.1f} min | ~{epochs} | "
              f"{sequential_s / epochs:.3f} |")
        print(f"\nprocesses vs one after another: {sequential_s / ensemble_s:.2f}x")
    print(f"\nthe ensemble adds {(ensemble_s - single_s) / 60:.1f} min to the single network "
          f"({ensemble_s / single_s:.2f}x its time)")


if __name__ == "__main__":
    main()
