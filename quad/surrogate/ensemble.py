"""An ensemble of surrogates (quad.surrogate.network): members that differ in seed and data order.

Member k is trained with seed ``train.seed + k`` (initial weights and minibatch order), on the
same split and so with the same normalisation; the ensemble's prediction is the members' mean,
and their standard deviation is its uncertainty. Ensembles from ``train.seed`` = 0, 5, 10, ...
with 5 members use disjoint seed sets.

Files: a folder holding ``member-NN.npz`` (each a Surrogate file, loaded through
Surrogate.load: no pickle) and ``ensemble.json`` (format, member count, seeds).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch import nn

from quad.config.fields import short
from quad.store.io import InputFileError, read_input_bytes, write_text_atomic
from quad.surrogate.network import NormalisedModel, Surrogate

FORMAT = "quad-ensemble-1"
MAX_HEADER_BYTES = 1 << 20
"""The largest ensemble.json read (1 MiB): it holds a format, a count and a list of seeds."""


class Ensemble(NormalisedModel):
    """Members (Surrogates) with one normalisation; the interface optimise and validate use (as Surrogate's).
    Each member normalises its own input (Surrogate.scaled_from_log_q): the gradient that optimise
    takes through the mean is the sum of the members' own, as the train stage's results were made."""

    def __init__(self, members: list[Surrogate], seeds: list[int]):
        if not members:
            raise ValueError("ensemble: no members")
        first = members[0].norm
        for m in members[1:]:
            if not all(np.array_equal(getattr(first, k), getattr(m.norm, k)) for k in vars(first)):
                raise ValueError("ensemble: members trained with different normalisations")
        super().__init__(first)
        self.members, self.seeds = members, seeds
        self.network = nn.ModuleList([m.network for m in members])     # for .parameters()

    def scaled_members(self, log_q: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        """Differentiable: (M, N, 13) scaled outputs of every member."""
        return torch.stack([m.scaled_from_log_q(log_q, desired) for m in self.members])

    def scaled_from_log_q(self, log_q: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        """Differentiable: the members' mean (N, 13), scaled."""
        return self.scaled_members(log_q, desired).mean(dim=0)

    def predict_members(self, inputs: np.ndarray) -> np.ndarray:
        """Raw inputs (N, 24) -> norms (M, N, 13) per member."""
        return np.stack([m.predict(inputs) for m in self.members])

    def save(self, folder: str | Path) -> None:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.glob("member-*.npz"):
            old.unlink()
        for k, m in enumerate(self.members):
            m.save(folder / f"member-{k:02d}.npz")
        write_text_atomic(folder / "ensemble.json",
                          json.dumps({"format": FORMAT, "members": len(self.members), "seeds": self.seeds}) + "\n")

    @staticmethod
    def load(folder: str | Path) -> Ensemble:
        """The ensemble of a folder; ValueError (one line) names the folder or file and the problem."""
        folder = Path(folder)
        path = folder / "ensemble.json"
        if not folder.is_dir():
            raise ValueError(f"{folder}: not an ensemble folder (not a directory)")
        try:  # a regular file, checked before it is opened: a FIFO or a device never blocks
            data = read_input_bytes(path, what="ensemble.json", max_bytes=MAX_HEADER_BYTES)
        except InputFileError as exc:
            if not exc.missing:
                raise
            raise ValueError(f"{folder}: not an ensemble folder ({exc.reason})") from None
        try:
            header = json.loads(data)
        except ValueError as exc:
            raise ValueError(f"{path}: not JSON ({short(exc, 100, quote=False)})") from None
        if not isinstance(header, dict):
            raise ValueError(f"{path}: not a JSON object")
        if header.get("format") != FORMAT:
            raise ValueError(f"{path}: format {short(header.get('format'))}, expected {FORMAT!r}")
        n, seeds = header.get("members"), header.get("seeds")
        if type(n) is not int or n < 1:
            raise ValueError(f"{path}: members {short(n)}, expected a count >= 1")
        if not isinstance(seeds, list) or len(seeds) != n or any(type(s) is not int for s in seeds):
            raise ValueError(f"{path}: seeds {short(seeds)}, expected a list of {n} integers")
        names = [f"member-{k:02d}.npz" for k in range(n)]
        for name in names:
            if not (folder / name).exists() and not (folder / name).is_symlink():
                raise ValueError(f"{folder / name}: missing; {path.name} declares {n} members")
        extra = sorted(p.name for p in folder.glob("member-*.npz") if p.name not in names)
        if extra:
            raise ValueError(f"{path}: declares {n} members, the folder also holds {short(extra)}")
        members = [Surrogate.load(folder / name) for name in names]
        try:
            return Ensemble(members, seeds)
        except ValueError as exc:
            raise ValueError(f"{folder}: {exc}") from None
