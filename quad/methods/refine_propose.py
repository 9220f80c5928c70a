"""Batch proposals of the refinement: per node, ``per_node`` ln Q that minimise a lower confidence bound.

The acquisition is the ensemble's lower confidence bound of the composite,
``LCB(ln Q) = mean - kappa x std`` over the members (optimism under uncertainty: where the members
disagree the composite may be lower than their mean says; kappa = 0 is pure exploitation).

Per node, S starts (the current schedule's ln Q, the node's best seen ln Q, ``random_starts`` draws
uniform in the box) each descend the LCB by Adam for ``iterations`` steps, every step projected onto
a box trust region: the intersection of [ln lo, ln hi] with ``start +- trust_radius`` per element
(TuRBO's box trust region, of a fixed size, around each start: the tuned Q and the best seen are
where the node's data are, so the proposals stay where the ensemble has evidence, and the random
starts add global exploration). All starts of all nodes descend together, as one batch.

Of the S descended points a node keeps ``per_node`` by a greedy diverse selection: in order of LCB,
a point is taken if its Euclidean ln-Q distance to every point taken is at least ``min_distance``;
if fewer than ``per_node`` pass, the rest are filled farthest-first (the point whose distance to the
nearest taken point is largest), so a batch never holds duplicates while distinct points remain
(batch Bayesian optimisation's "kriging believer"-free alternative: a distance penalty, cheap and
deterministic).
"""

from __future__ import annotations

import numpy as np
import torch


def random_starts(rng: np.random.Generator, n_nodes: int, count: int, lo: float, hi: float) -> np.ndarray:
    """(n_nodes, count, 12) ln Q uniform in [lo, hi] (ln units)."""
    return rng.uniform(lo, hi, size=(n_nodes, count, 12))


def descend(ensemble, desired: np.ndarray, starts: np.ndarray, *, lo: float, hi: float, kappa: float,
            trust_radius: float, iterations: int, learning_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Minimise the LCB from every start. desired (N, 12), starts (N, S, 12) ln Q ->
    (points (N, S, 12) ln Q, lcb (N, S))."""
    n, s, _ = starts.shape
    start = torch.as_tensor(np.clip(starts, lo, hi).reshape(n * s, 12), dtype=torch.float32)
    lower = torch.clamp(start - trust_radius, min=lo)
    upper = torch.clamp(start + trust_radius, max=hi)
    d = torch.as_tensor(np.repeat(desired, s, axis=0), dtype=torch.float32)
    x = start.clone().requires_grad_(True)
    for p in ensemble.network.parameters():
        p.requires_grad_(False)
    optimiser = torch.optim.Adam([x], lr=learning_rate)

    def lcb() -> torch.Tensor:
        mean, std = ensemble.composite_stats(x, d)
        return mean - kappa * std

    for _ in range(iterations):
        optimiser.zero_grad()
        lcb().sum().backward()
        optimiser.step()
        with torch.no_grad():
            x.copy_(torch.maximum(torch.minimum(x, upper), lower))
    with torch.no_grad():
        value = lcb()
    return x.detach().numpy().astype(float).reshape(n, s, 12), value.numpy().astype(float).reshape(n, s)


def diverse_select(points: np.ndarray, values: np.ndarray, count: int, min_distance: float) -> np.ndarray:
    """Indices (count,) of points (S, 12) chosen greedily by value (lower first) at least min_distance
    apart, then farthest-first. count <= S."""
    if count > len(points):
        raise ValueError(f"{count} proposals asked of {len(points)} candidates")
    order = np.argsort(values, kind="stable")
    taken: list[int] = []
    for i in order:
        if len(taken) == count:
            break
        if all(np.linalg.norm(points[i] - points[j]) >= min_distance for j in taken):
            taken.append(int(i))
    while len(taken) < count:
        rest = [int(i) for i in order if int(i) not in taken]
        gaps = [min(np.linalg.norm(points[i] - points[j]) for j in taken) for i in rest]
        taken.append(rest[int(np.argmax(gaps))])
    return np.array(taken, dtype=int)


def propose(ensemble, desired: np.ndarray, starts: np.ndarray, *, per_node: int, lo: float, hi: float,
            kappa: float, trust_radius: float, iterations: int, learning_rate: float, min_distance: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """(proposals (N, per_node, 12) ln Q, their LCB (N, per_node)); starts (N, S, 12) with S >= per_node."""
    points, values = descend(ensemble, desired, starts, lo=lo, hi=hi, kappa=kappa, trust_radius=trust_radius,
                             iterations=iterations, learning_rate=learning_rate)
    picks = np.stack([diverse_select(points[i], values[i], per_node, min_distance) for i in range(len(points))])
    rows = np.arange(len(points))[:, None]
    return points[rows, picks], values[rows, picks]
