"""The one ensemble of surrogate networks: members under one normalisation (a single network is an ensemble of one).

The train stage's members differ in seed and data order: member k is trained with seed
``train.seed + k`` (initial weights and minibatch order), on the same split and so with the same
normalisation. The refinement's members are those, warm-started on bootstrap resamples
(quad.surrogate.bootstrap). Either way the prediction is the members' mean, and their spread over
members (:meth:`Ensemble.composite_stats`, the one definition: the population standard deviation
of the predicted composite, in its units) is the uncertainty. Ensembles from ``train.seed`` = 0,
5, 10, ... with 5 members use disjoint seed sets.

Members are ``torch.nn.Module`` s mapping normalised inputs (n, 24) to scaled outputs (n, 13) (the
network of quad.surrogate.network; tests use small polynomial models). Every member normalises
its own copy of the input, so the gradient through the mean is the sum of the members' gradients.

Files: a folder holding ``member-NN.npz`` (each a Surrogate file, loaded through Surrogate.load:
no pickle) and ``ensemble.json`` (format, member count, seeds); and, for the refinement's rounds,
every member's weights in one npz (:meth:`Ensemble.save_state`, :meth:`Ensemble.with_state`).
"""

from __future__ import annotations

import copy
import io
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import nn

from quad.config.fields import short
from quad.store.io import (
    InputFileError,
    open_input_file,
    parse_json,
    read_input_bytes,
    write_bytes_atomic,
    write_text_atomic,
)
from quad.surrogate.network import N_LOG_INPUTS, Normalisation, NormalisedModel, Surrogate, transform_inputs

FORMAT = "quad-ensemble-1"
MAX_HEADER_BYTES = 1 << 20
"""The largest ensemble.json read (1 MiB): it holds a format, a count and a list of seeds."""
MAX_STATE_BYTES = 1 << 36
"""The bound on a save_state file read back (every member's weights)."""


class Ensemble(NormalisedModel):
    """Members (nn.Module: normalised inputs (n, 24) -> scaled outputs (n, 13)) under one Normalisation.

    seeds: the train stage's member seeds; hidden_layers, hidden_units: the members' architecture
    (the network of quad.surrogate.network), needed to save the ensemble as a folder of model files."""

    def __init__(self, members: Sequence[nn.Module], norm: Normalisation, *, seeds: Sequence[int] | None = None,
                 hidden_layers: int | None = None, hidden_units: int | None = None):
        if not members:
            raise ValueError("ensemble: no members")
        super().__init__(norm)
        self.members = [m.eval() for m in members]
        self.network = nn.ModuleList(self.members)      # for .parameters()
        self.seeds = None if seeds is None else list(seeds)
        self.hidden_layers, self.hidden_units = hidden_layers, hidden_units

    @staticmethod
    def of_surrogates(models: Sequence[Surrogate], seeds: Sequence[int]) -> Ensemble:
        """The ensemble of trained networks (the train stage's members), which must share one normalisation."""
        if not models:
            raise ValueError("ensemble: no members")
        first = models[0]
        for m in models[1:]:
            if not all(np.array_equal(getattr(first.norm, k), getattr(m.norm, k)) for k in vars(first.norm)):
                raise ValueError("ensemble: members trained with different normalisations")
            if (m.hidden_layers, m.hidden_units) != (first.hidden_layers, first.hidden_units):
                raise ValueError("ensemble: members of different architectures")
        return Ensemble([m.network for m in models], first.norm, seeds=seeds, hidden_layers=first.hidden_layers,
                        hidden_units=first.hidden_units)

    def with_members(self, members: Sequence[nn.Module]) -> Ensemble:
        """An ensemble of other members (retrained copies) with this one's normalisation and architecture
        (and its seeds, if there are as many members)."""
        seeds = self.seeds if self.seeds is not None and len(self.seeds) == len(members) else None
        return Ensemble(members, self.norm, seeds=seeds, hidden_layers=self.hidden_layers,
                        hidden_units=self.hidden_units)

    def member(self, k: int) -> Surrogate:
        """Member k as a single network (its model file is the train stage's data/model.npz for k = 0)."""
        if self.hidden_layers is None or self.hidden_units is None:
            raise ValueError("ensemble: members of unknown architecture are not networks of quad.surrogate.network")
        return Surrogate(self.members[k], self.norm, hidden_layers=self.hidden_layers, hidden_units=self.hidden_units)

    # ------------------------------------------------------------------------------------ prediction

    def scaled_members(self, log_q: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        """Differentiable: log Q (n, 12), desired state (n, 12) -> every member's scaled outputs (M, n, 13)."""
        return torch.stack([m(self.normalised(log_q, desired)) for m in self.members])

    def scaled_from_log_q(self, log_q: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        """Differentiable: the members' mean (n, 13), scaled (what the optimise stage optimises through)."""
        return self.scaled_members(log_q, desired).mean(dim=0)

    def composite_stats(self, log_q: torch.Tensor, desired: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Differentiable (mean, std over members) of the predicted composite in its units, each (n,):
        the population standard deviation (0 for an ensemble of one)."""
        c = self.scaled_members(log_q, desired)[..., -1] * self._scale[-1] + self._min[-1]
        std = c.std(dim=0, unbiased=False) if len(self.members) > 1 else torch.zeros_like(c[0])
        return c.mean(dim=0), std

    def predict_composite_stats(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Raw inputs (n, 24) -> (mean, std over members) of the predicted composite, each (n,)."""
        x = torch.as_tensor(transform_inputs(inputs), dtype=torch.float32)
        with torch.no_grad():
            mean, std = self.composite_stats(x[:, :N_LOG_INPUTS], x[:, N_LOG_INPUTS:])
        return mean.numpy().astype(float), std.numpy().astype(float)

    def predict_members(self, inputs: np.ndarray) -> np.ndarray:
        """Raw inputs (n, 24) -> norms (M, n, 13) per member."""
        x = torch.as_tensor(transform_inputs(inputs), dtype=torch.float32)
        with torch.no_grad():
            out = self.unscale(self.scaled_members(x[:, :N_LOG_INPUTS], x[:, N_LOG_INPUTS:]))
        return out.numpy().astype(float)

    # ------------------------------------------------------------------------------------ files

    def save(self, folder: str | Path) -> None:
        """The folder of model files (member-NN.npz) and ensemble.json."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.glob("member-*.npz"):
            old.unlink()
        for k in range(len(self.members)):
            self.member(k).save(folder / f"member-{k:02d}.npz")
        seeds = self.seeds if self.seeds is not None else list(range(len(self.members)))
        write_text_atomic(folder / "ensemble.json",
                          json.dumps({"format": FORMAT, "members": len(self.members), "seeds": seeds}) + "\n")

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
            header = parse_json(data)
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
        models = [Surrogate.load(folder / name) for name in names]
        try:
            return Ensemble.of_surrogates(models, seeds)
        except ValueError as exc:
            raise ValueError(f"{folder}: {exc}") from None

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
        return self.with_members(members)
