"""Stage `robust_train`: the robust surrogate (quad.surrogate.robust_model) on the robust dataset.

The loss of a minibatch is the mean squared error of the 13 scaled norms over its rollouts that
walked (a fallen rollout's norms, held from its fall, are not what the Q gives when it walks, so
they are left out: section train's include_fallen is not used here) plus robust.train.fall_weight
times the binary cross-entropy of the fall head's logit against the fall label, over every rollout.
Otherwise as stage `train`: Adam, minibatches in an order drawn from train.seed, a fixed number of
torch threads, deterministic kernels, early stopping on the validation loss (the same sum).

Metrics: the validation and test losses, R^2 per norm on the walked test rollouts, and for the
fall head on the test split: the Brier score, the mean predicted P(fall) beside the observed fall
rate, and the ROC AUC (None when the split holds no fall or only falls).
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np
import polars as pl
import torch

from quad.columns import NORM_COLUMNS
from quad.config import TrainConfig
from quad.sim.disturbance_draw import DRAW_COLUMNS
from quad.study.train import r2_scores
from quad.surrogate.fitting import fit_early_stopping
from quad.surrogate.network import Normalisation, build_network, transform_inputs
from quad.surrogate.robust_model import LOG_FLOOR, ROBUST_INPUTS, ROBUST_OUTPUTS, RobustSurrogate, robust_inputs

N_NORMS = len(NORM_COLUMNS)


def split_arrays(frame: pl.DataFrame, split: str, nominal_friction: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(inputs (N, 22), norms (N, 13), fell (N,) bool) of one split."""
    part = frame.filter(pl.col("split") == split)
    return (robust_inputs(part, nominal_friction), part.select(NORM_COLUMNS).to_numpy().astype(float),
            part["fell"].to_numpy().astype(bool))


def fit_normalisation(x: np.ndarray, norms: np.ndarray, fell: np.ndarray) -> Normalisation:
    """Inputs (N, 22) standardised over every training rollout (as Normalisation.fit: log Q, a column
    that does not vary gets std 1); the 13 norms' logs scaled by the walked rollouts' min and max;
    p_fall kept as it is (min 0, scale 1)."""
    t = transform_inputs(x)
    std = t.std(axis=0)
    walked = np.log(np.maximum(norms[~fell], LOG_FLOOR))
    lo, hi = walked.min(axis=0), walked.max(axis=0)
    return Normalisation(input_mean=t.mean(axis=0), input_std=np.where(std > 1e-9, std, 1.0),
                         target_min=np.append(lo, 0.0),
                         target_scale=np.append(np.where(hi - lo > 1e-12, hi - lo, 1.0), 1.0))


def auc(score: np.ndarray, label: np.ndarray) -> float | None:
    """ROC AUC of scores for a boolean label (ties count half); None without both classes."""
    pos, neg = score[label], score[~label]
    if not len(pos) or not len(neg):
        return None
    greater = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return float(greater / (len(pos) * len(neg)))


def train_robust(frame: pl.DataFrame, cfg: TrainConfig, *, fall_weight: float, nominal_friction: float,
                 init: RobustSurrogate | None = None, log: Callable[[str], None] = print
                 ) -> tuple[RobustSurrogate, list[dict], dict]:
    """Returns (model, history rows {epoch, train_loss, val_loss}, metrics); cfg: section train. With
    ``init``, training starts from a copy of its weights and keeps its normalisation (a warm start:
    quad.methods.robust_refine), for cfg.max_epochs epochs."""
    missing = [c for c in (*DRAW_COLUMNS, "fell", "split") if c not in frame.columns]
    if missing:
        raise ValueError(f"robust_train: the dataset has no column {missing[0]!r} (a nominal dataset? the robust "
                         "surrogate learns from robust_dataset's rows, which carry each rollout's draw)")
    x_train, y_train, f_train = split_arrays(frame, "train", nominal_friction)
    x_val, y_val, f_val = split_arrays(frame, "val", nominal_friction)
    x_test, y_test, f_test = split_arrays(frame, "test", nominal_friction)
    if len(x_train) == 0 or len(x_val) == 0 or f_train.all():
        raise ValueError(f"robust_train: {len(x_train)} training ({int((~f_train).sum())} walked) and {len(x_val)} "
                         "validation rollouts; each must be > 0 (dataset.val_fraction, robust.collect.rollouts)")
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    torch.use_deterministic_algorithms(True)
    if init is None:
        norm = fit_normalisation(x_train, y_train, f_train)
        network = build_network(len(ROBUST_INPUTS), len(ROBUST_OUTPUTS), cfg.hidden_layers, cfg.hidden_units)
        model = RobustSurrogate(network, norm, hidden_layers=cfg.hidden_layers, hidden_units=cfg.hidden_units)
    else:
        norm, network = init.norm, copy.deepcopy(init.network)
        model = RobustSurrogate(network, norm, hidden_layers=init.hidden_layers, hidden_units=init.hidden_units)
        for p in network.parameters():
            p.requires_grad_(True)
    mean, std = (torch.as_tensor(a, dtype=torch.float32) for a in (norm.input_mean, norm.input_std))

    def tensors(x, y, fell):
        empty = torch.zeros((0, len(ROBUST_INPUTS)))
        t = torch.as_tensor(transform_inputs(x), dtype=torch.float32) if len(x) else empty
        scaled = model.scale(y) if len(y) else np.zeros((0, N_NORMS))
        return ((t - mean) / std, torch.as_tensor(scaled, dtype=torch.float32),
                torch.as_tensor(fell, dtype=torch.float32))

    logits_of = network[:-1]                              # the layers before the final sigmoid
    bce = torch.nn.BCEWithLogitsLoss()

    def loss_of(x, y, fell):
        z = logits_of(x)
        walked = 1.0 - fell
        sq = ((torch.sigmoid(z[:, :N_NORMS]) - y) ** 2).mean(dim=1)
        norm_loss = (sq * walked).sum() / walked.sum().clamp(min=1.0)
        return norm_loss + fall_weight * bce(z[:, N_NORMS], fell)

    train_t, val_t, test_t = tensors(x_train, y_train, f_train), tensors(x_val, y_val, f_val), \
        tensors(x_test, y_test, f_test)
    optimiser = torch.optim.Adam(network.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay,
                                 foreach=True)
    generator = torch.Generator().manual_seed(cfg.seed)

    def evaluate(t) -> float:
        if len(t[0]) == 0:
            return float("nan")
        network.eval()
        with torch.no_grad():
            return float(loss_of(*t))

    xt, yt, ft = train_t
    history, best_epoch = fit_early_stopping(
        network, optimiser, n_train=len(xt), batch_loss=lambda batch: loss_of(xt[batch], yt[batch], ft[batch]),
        val_loss=lambda: evaluate(val_t), cfg=cfg, generator=generator, log=log, name="robust_train")
    metrics: dict = {"val_loss": evaluate(val_t), "test_loss": evaluate(test_t), "best_epoch": best_epoch,
                     "epochs": len(history), "train_rollouts": len(xt), "train_falls": int(f_train.sum()),
                     "val_rollouts": len(x_val), "test_rollouts": len(x_test), "test_falls": int(f_test.sum())}
    if len(x_test):
        predicted = model.predict(x_test)
        walked = ~f_test
        if walked.any():
            r2 = r2_scores(predicted[walked, :N_NORMS], y_test[walked])
            metrics["test_r2_walked"] = {name: (None if np.isnan(v) else float(v))
                                         for name, v in zip(NORM_COLUMNS, r2, strict=True)}
        p_fall = predicted[:, N_NORMS]
        metrics["test_fall"] = {"brier": float(np.mean((p_fall - f_test) ** 2)), "mean_predicted": float(p_fall.mean()),
                                "observed_rate": float(f_test.mean()), "auc": auc(p_fall, f_test)}
    return model, history, metrics
