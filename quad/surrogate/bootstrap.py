"""The refinement's surrogate: an ensemble of networks sharing one normalisation, and its warm-start retraining.

:class:`Ensemble` has the interface of :class:`~quad.surrogate.network.Surrogate` that the optimise
stage uses (``scaled_from_log_q`` gives the members' mean, ``scale``, ``unscale``, ``network``,
``predict``), so :func:`quad.study.optimise.optimise` re-optimises the schedule through the
ensemble mean unchanged, plus :meth:`Ensemble.composite_stats`: the mean and the members' standard
deviation of the predicted composite (the exploration term of the proposals).

Members (:func:`bootstrap_members`): the train stage's ensemble members (quad.surrogate.ensemble:
seeds train.seed + k) as they are, the first ``refine.ensemble`` of them; if refine.ensemble asks for
more, the extra members are copies of them warm-started on bootstrap resamples of the training rows
(a bootstrap ensemble, as in Osband et al.'s bootstrapped networks). Every round every member is retrained
from its own weights (:func:`fine_tune`) on its own bootstrap resample of the grown data, for
``refine.epochs`` epochs at ``refine.train_learning_rate``: the resample, the minibatch order and
nothing else are drawn from a generator seeded by (refine.seed, round, member); torch runs with a
fixed thread count and deterministic kernels, as in the train stage, so the same data give the same
weights byte for byte.

Members are any ``torch.nn.Module`` mapping normalised inputs (n, 24) to scaled outputs (n, 13)
(tests use a small polynomial model); :meth:`Ensemble.save_state` / :meth:`Ensemble.with_state`
store and restore their weights (npz, no pickle).
"""

from __future__ import annotations

import copy
import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import nn

from quad.sampling import derive_seed
from quad.store.io import open_input_file, write_bytes_atomic
from quad.surrogate.network import Normalisation, NormalisedModel, Surrogate, transform_inputs

MAX_STATE_BYTES = 1 << 36
"""The bound on a save_state file read back (every member's weights)."""


class Ensemble(NormalisedModel):
    """Members (nn.Module: normalised inputs (n, 24) -> scaled outputs (n, 13)) under one Normalisation."""

    def __init__(self, members: Sequence[nn.Module], norm: Normalisation):
        super().__init__(norm)
        self.members = [m.eval() for m in members]
        self.network = nn.ModuleList(self.members)

    def scaled_members(self, log_q: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        """log Q (n, 12), desired state (n, 12) -> every member's scaled outputs (M, n, 13)."""
        x = self.normalised(log_q, desired)
        return torch.stack([m(x) for m in self.members])

    def scaled_from_log_q(self, log_q: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        """The members' mean (n, 13) (what the optimise stage optimises through)."""
        return self.scaled_members(log_q, desired).mean(dim=0)

    def composite_stats(self, log_q: torch.Tensor, desired: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Differentiable (mean, std over members) of the predicted composite in its units, each (n,)."""
        c = self.scaled_members(log_q, desired)[..., -1] * self._scale[-1] + self._min[-1]
        std = c.std(dim=0, unbiased=False) if len(self.members) > 1 else torch.zeros_like(c[0])
        return c.mean(dim=0), std

    def save_state(self, path: str | Path) -> None:
        """Every member's weights as one npz (atomic)."""
        arrays = {f"m{i:03d}/{k}": v.detach().numpy() for i, m in enumerate(self.members)
                  for k, v in m.state_dict().items()}
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        write_bytes_atomic(path, buf.getvalue())

    def with_state(self, path: str | Path) -> Ensemble:
        """A copy of this ensemble with the weights of a save_state file (same members' shapes)."""
        with (open_input_file(path, what="ensemble state", max_bytes=MAX_STATE_BYTES) as f,
              np.load(f, allow_pickle=False) as z):
            arrays = {k: z[k] for k in z.files}
        members = copy.deepcopy(self.members)
        for i, m in enumerate(members):
            prefix = f"m{i:03d}/"
            m.load_state_dict({k[len(prefix):]: torch.as_tensor(v) for k, v in arrays.items()
                               if k.startswith(prefix)})
        return Ensemble(members, self.norm)


def _generator(seed: int, round_index: int, member: int) -> torch.Generator:
    entropy = derive_seed(seed, round_index + 1, member, 0xE25)
    return torch.Generator().manual_seed(entropy)


def fine_tune(ensemble: Ensemble, inputs: np.ndarray, targets: np.ndarray, *, epochs: int, learning_rate: float,
              batch_size: int, seed: int, round_index: int, threads: int, members: Sequence[int] | None = None,
              new_rows: int = 0, replay_rows: int = 0) -> Ensemble:
    """A new ensemble: each member (or those listed) trained further from its weights on a bootstrap resample
    of (inputs (N, 24) raw, targets (N, 13) norms), MSE of the scaled outputs, Adam; the others copied.

    The resample: the last ``new_rows`` rows (the refinement's) resampled in full, plus ``replay_rows`` drawn
    from the others (a replay sample of the collection, so that a warm start does not forget it and costs a
    fraction of an epoch on the whole dataset); replay_rows 0 (or >= the others): all of them resampled."""
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True)
    x = torch.as_tensor(transform_inputs(inputs), dtype=torch.float32)
    y = torch.as_tensor(ensemble.scale(targets), dtype=torch.float32)
    xn = (x - ensemble._mean) / ensemble._std
    chosen = range(len(ensemble.members)) if members is None else members
    out = copy.deepcopy(ensemble.members)
    loss_fn = nn.MSELoss()
    for i in chosen:
        net = out[i].train()
        for p in net.parameters():
            p.requires_grad_(True)
        gen = _generator(seed, round_index, i)
        old = len(x) - new_rows
        draw = old if replay_rows <= 0 or replay_rows >= old else replay_rows
        sample = torch.cat([torch.randint(old, (draw,), generator=gen),
                            old + torch.randint(max(new_rows, 1), (new_rows,), generator=gen)])
        optimiser = torch.optim.Adam(net.parameters(), lr=learning_rate)
        for _ in range(epochs):
            order = sample[torch.randperm(len(sample), generator=gen)]
            for start in range(0, len(order), batch_size):
                batch = order[start:start + batch_size]
                optimiser.zero_grad()
                loss_fn(net(xn[batch]), y[batch]).backward()
                optimiser.step()
        net.eval()
    return Ensemble(out, ensemble.norm)


def bootstrap_members(models: Sequence[Surrogate], members: int, inputs: np.ndarray, targets: np.ndarray, *,
                      epochs: int,
                      learning_rate: float, batch_size: int, seed: int, threads: int, replay_rows: int = 0
                      ) -> Ensemble:
    """The initial ensemble: the train stage's members (the first ``members``), and bootstrap warm starts of
    them (member i a copy of member i mod len(models)) where more are asked."""
    start = Ensemble([copy.deepcopy(models[i % len(models)].network) for i in range(members)], models[0].norm)
    if members <= len(models):
        return start
    return fine_tune(start, inputs, targets, epochs=epochs, learning_rate=learning_rate, batch_size=batch_size,
                     seed=seed, round_index=-1, threads=threads, members=range(len(models), members),
                     replay_rows=replay_rows)
