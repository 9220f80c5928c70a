"""The refinement's members: the train stage's ensemble warm-started on bootstrap resamples.

Members (:func:`bootstrap_members`): the train stage's ensemble members (quad.surrogate.ensemble:
seeds train.seed + k) as they are, the first ``refine.ensemble`` of them; if refine.ensemble asks for
more, the extra members are copies of them warm-started on bootstrap resamples of the training rows
(a bootstrap ensemble, as in Osband et al.'s bootstrapped networks). Every round every member is retrained
from its own weights (:func:`fine_tune`) on its own bootstrap resample of the grown data, for
``refine.epochs`` epochs at ``refine.train_learning_rate``: the resample, the minibatch order and
nothing else are drawn from a generator seeded by (refine.seed, round, member); torch runs with a
fixed thread count and deterministic kernels, as in the train stage, so the same data give the same
weights byte for byte. Both return a :class:`quad.surrogate.ensemble.Ensemble`.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from quad.sampling import derive_seed
from quad.surrogate.ensemble import Ensemble
from quad.surrogate.network import transform_inputs

MAX_STATE_BYTES = 1 << 36
"""The bound on a save_state file read back (every member's weights)."""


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
    return ensemble.with_members(out)


def bootstrap_members(trained: Ensemble, members: int, inputs: np.ndarray, targets: np.ndarray, *, epochs: int,
                      learning_rate: float, batch_size: int, seed: int, threads: int, replay_rows: int = 0
                      ) -> Ensemble:
    """The initial ensemble: the train stage's members (the first ``members``), and bootstrap warm starts of
    them (member i a copy of member i mod len(trained.members)) where more are asked."""
    m = len(trained.members)
    start = trained.with_members([copy.deepcopy(trained.members[i % m]) for i in range(members)])
    if members <= m:
        return start
    return fine_tune(start, inputs, targets, epochs=epochs, learning_rate=learning_rate, batch_size=batch_size,
                     seed=seed, round_index=-1, threads=threads, members=range(m, members),
                     replay_rows=replay_rows)
