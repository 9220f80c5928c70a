"""The training loop of the surrogates (stages train and robust_train): mini-batch Adam with early
stopping on the validation loss, the best epoch's weights kept.

Every epoch draws its batch order from ``generator`` (seeded by train.seed), so the same data,
config and seed give the same weights bit for bit on one float path.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable

import torch

from quad.config import TrainConfig


def fit_early_stopping(network: torch.nn.Module, optimiser: torch.optim.Optimizer, *, n_train: int,
                       batch_loss: Callable[[torch.Tensor], torch.Tensor], val_loss: Callable[[], float],
                       cfg: TrainConfig, generator: torch.Generator, log: Callable[[str], None],
                       name: str) -> tuple[list[dict], int]:
    """Train ``network`` for up to cfg.max_epochs epochs of cfg.batch_size batches (batch_loss(index
    tensor of the batch's training rows) -> the batch's mean loss), stopping once cfg.patience epochs
    bring no better val_loss(); then load the best epoch's weights and leave the network in eval
    mode. Returns (one {"epoch", "train_loss", "val_loss"} per epoch, the best epoch). ``name``
    prefixes the progress lines (every 10th epoch, the first and the stop)."""
    history: list[dict] = []
    best = (float("inf"), -1, copy.deepcopy(network.state_dict()))
    start = time.perf_counter()
    for epoch in range(1, cfg.max_epochs + 1):
        network.train()
        order = torch.randperm(n_train, generator=generator)
        total = 0.0
        for i in range(0, n_train, cfg.batch_size):
            batch = order[i:i + cfg.batch_size]
            optimiser.zero_grad()
            loss = batch_loss(batch)
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(batch)
        train_loss, val = total / n_train, val_loss()
        history.append({"epoch": epoch, "train_loss": train_loss, "val_loss": val})
        if val < best[0]:
            best = (val, epoch, copy.deepcopy(network.state_dict()))
        if epoch % 10 == 0 or epoch == 1:
            log(f"{name}: epoch {epoch}: train {train_loss:.5f}, val {val:.5f} (best {best[0]:.5f} at {best[1]}), "
                f"{time.perf_counter() - start:.0f} s")
        if epoch - best[1] >= cfg.patience:
            log(f"{name}: early stop at epoch {epoch} (no better validation loss for {cfg.patience} epochs)")
            break
    network.load_state_dict(best[2])
    network.eval()
    return history, best[1]
