"""Stage `train` (§IV-C): fit the surrogate on the train split, early-stop on the val split.

Adam on the mean squared error of the scaled outputs, minibatches in an order drawn from a
generator seeded by train.seed, a fixed number of torch threads and deterministic kernels:
the same dataset and params give the same weights, byte for byte (on one machine type).
The weights kept are those of the epoch with the lowest validation loss.

Metrics (DVC): validation and test MSE (scaled outputs), R^2 per output on the test split
(in the outputs' units); the loss curves per epoch are a DVC plot.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import queue
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import polars as pl
import torch

from quad.columns import INPUT_COLUMNS, NORM_COLUMNS
from quad.config import TrainConfig
from quad.surrogate.ensemble import Ensemble
from quad.surrogate.fitting import fit_early_stopping
from quad.surrogate.network import Normalisation, Surrogate, build_network, transform_inputs


def _arrays(frame: pl.DataFrame, split: str) -> tuple[np.ndarray, np.ndarray]:
    part = frame.filter(pl.col("split") == split)
    return part.select(INPUT_COLUMNS).to_numpy().astype(float), part.select(NORM_COLUMNS).to_numpy().astype(float)


def r2_scores(predicted: np.ndarray, actual: np.ndarray) -> np.ndarray:
    """Coefficient of determination per column (N, C) -> (C,)."""
    ss_res = ((actual - predicted) ** 2).sum(axis=0)
    ss_tot = ((actual - actual.mean(axis=0)) ** 2).sum(axis=0)
    return 1.0 - ss_res / np.where(ss_tot > 0, ss_tot, np.nan)


def train(frame: pl.DataFrame, cfg: TrainConfig, *, log: Callable[[str], None] = print
          ) -> tuple[Surrogate, list[dict], dict]:
    """Returns (model, history rows {epoch, train_loss, val_loss}, metrics)."""
    if not cfg.include_fallen:
        frame = frame.filter(~pl.col("fell"))
    x_train, y_train = _arrays(frame, "train")
    x_val, y_val = _arrays(frame, "val")
    x_test, y_test = _arrays(frame, "test")
    if len(x_train) == 0 or len(x_val) == 0:
        raise ValueError(f"train: {len(x_train)} training and {len(x_val)} validation rollouts; both must be > 0 "
                         "(dataset.val_fraction, collect.rollouts)")
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    torch.use_deterministic_algorithms(True)
    norm = Normalisation.fit(x_train, y_train)
    network = build_network(len(INPUT_COLUMNS), len(NORM_COLUMNS), cfg.hidden_layers, cfg.hidden_units)
    model = Surrogate(network, norm, hidden_layers=cfg.hidden_layers, hidden_units=cfg.hidden_units)

    def tensors(x: np.ndarray, y: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Network inputs (N, 24), standardised once here (elementwise: the same bits as per batch) and
        scaled targets (N, 13)."""
        t = torch.as_tensor(transform_inputs(x), dtype=torch.float32) if len(x) else torch.zeros((0, 24))
        return (t - mean) / std, torch.as_tensor(model.scale(y), dtype=torch.float32)

    # the standardisation of Surrogate.scaled_from_log_q, done once for the whole split
    mean, std = (torch.as_tensor(a, dtype=torch.float32) for a in (norm.input_mean, norm.input_std))

    (xt, yt), (xv, yv), (xs, ys) = tensors(x_train, y_train), tensors(x_val, y_val), tensors(x_test, y_test)
    # foreach: one kernel per operation over all parameters; the same bits as the per-tensor loop
    # (tests/test_pipeline.py), about 10 % less time per step here. fused would be faster but not bit-equal.
    optimiser = torch.optim.Adam(network.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay,
                                 foreach=True)
    generator = torch.Generator().manual_seed(cfg.seed)
    loss_fn = torch.nn.MSELoss()

    def evaluate(x: torch.Tensor, y: torch.Tensor) -> float:
        if len(x) == 0:
            return float("nan")
        network.eval()
        with torch.no_grad():
            return float(loss_fn(network(x), y))

    def batch_loss(batch: torch.Tensor) -> torch.Tensor:
        return loss_fn(network(xt[batch]), yt[batch])

    history, best_epoch = fit_early_stopping(network, optimiser, n_train=len(xt), batch_loss=batch_loss,
                                             val_loss=lambda: evaluate(xv, yv), cfg=cfg, generator=generator,
                                             log=log, name="train")
    metrics = {"val_mse": evaluate(xv, yv), "test_mse": evaluate(xs, ys), "best_epoch": best_epoch,
               "epochs": len(history), "train_rollouts": len(xt), "val_rollouts": len(xv), "test_rollouts": len(xs)}
    if len(x_test):
        r2 = r2_scores(model.predict(x_test), y_test)
        metrics["test_r2"] = {name: (None if np.isnan(v) else float(v)) for name, v in zip(NORM_COLUMNS, r2,
                                                                                         strict=True)}
    return model, history, metrics


def train_ensemble(frame: pl.DataFrame, cfg: TrainConfig, *, log: Callable[[str], None] = print
                   ) -> tuple[Ensemble, list[dict], dict]:
    """train.ensemble members, member k with seed train.seed + k; (ensemble, member 0's history, metrics:
    member 0's (the single-network figures) plus per-member best epochs and test MSE, and the ensemble
    mean's test MSE and R^2).

    Members train ``min(train.threads, train.ensemble)`` at a time, each in its own spawned process
    with ``threads // that`` torch threads (the default 2 threads, 5 members: two processes of one
    thread; one member: in this process, two threads). A member's weights do not depend on the
    process it trains in (tests/test_ensemble.py); on this machine's MKL one and two threads gave
    the same weights too (the committed ensemble did not change when the members moved to
    one-thread processes). Two one-thread processes train 1.2-1.5x the epochs per second of one
    two-thread process here (bench/bench_train.py)."""
    seeds = [cfg.seed + k for k in range(cfg.ensemble)]
    at_once = min(cfg.threads, cfg.ensemble)
    member_cfgs = [dataclasses.replace(cfg, seed=s, threads=max(1, cfg.threads // at_once)) for s in seeds]
    if at_once <= 1:
        results = [train(frame, c, log=lambda line, k=k: log(f"[member {k}] {line}"))
                   for k, c in enumerate(member_cfgs)]
    else:
        results = _train_in_processes(frame, member_cfgs, at_once, log)
    per_member = [{"seed": seed, "best_epoch": m["best_epoch"], "val_mse": m["val_mse"], "test_mse": m["test_mse"]}
                  for seed, (_, _, m) in zip(seeds, results, strict=True)]
    _, history, metrics = results[0]
    ensemble = Ensemble.of_surrogates([model for model, _, _ in results], seeds)
    metrics = dict(metrics, members=per_member)
    part = (frame if cfg.include_fallen else frame.filter(~pl.col("fell")))
    x_test, y_test = _arrays(part, "test")
    if len(x_test):
        predicted = ensemble.predict(x_test)
        metrics["ensemble_test_mse"] = float(np.mean((ensemble.scale(predicted) - ensemble.scale(y_test)) ** 2))
        r2 = r2_scores(predicted, y_test)
        metrics["ensemble_test_r2"] = {name: (None if np.isnan(v) else float(v))
                                       for name, v in zip(NORM_COLUMNS, r2, strict=True)}
        _, spread = ensemble.predict_composite_stats(x_test)
        metrics["ensemble_test_composite_std_mean"] = float(spread.mean())
    return ensemble, history, metrics


def _train_in_processes(frame: pl.DataFrame, member_cfgs: list[TrainConfig], processes: int,
                        log: Callable[[str], None]) -> list[tuple[Surrogate, list[dict], dict]]:
    """train() of each config in a pool of ``processes`` spawned processes (spawn: no inherited torch
    or polars thread state); their log lines reach ``log`` here, as they are written."""
    context = multiprocessing.get_context("spawn")
    lines = context.Queue()
    with ProcessPoolExecutor(processes, mp_context=context, initializer=_member_init, initargs=(lines,)) as pool:
        futures = [pool.submit(_train_member, frame, c, k) for k, c in enumerate(member_cfgs)]
        while not all(f.done() for f in futures):
            with contextlib.suppress(queue.Empty):
                log(lines.get(timeout=0.2))
    while True:                        # the pool has shut down: its processes flushed their last lines
        try:
            log(lines.get(timeout=0.1))
        except queue.Empty:
            return [f.result() for f in futures]


_LINES: queue.Queue | None = None      # a member process's channel for its log lines (set by _member_init)


def _member_init(lines: queue.Queue) -> None:
    global _LINES
    _LINES = lines


def _train_member(frame: pl.DataFrame, cfg: TrainConfig, k: int) -> tuple[Surrogate, list[dict], dict]:
    def log(line: str) -> None:
        if _LINES is not None:
            _LINES.put(f"[member {k}] {line}")
    return train(frame, cfg, log=log)
