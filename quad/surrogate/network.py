"""The network of §III-A: (Q, desired state) -> 12 error norms + composite, and its file.

Architecture: 24 inputs -> ``hidden_layers`` x ``hidden_units`` ReLU -> 13 sigmoid outputs
(the paper: 4 x 256). Normalisation lives with the weights:

- inputs: ``log(Q)`` for the 12 weights (they are sampled over three decades), the 12 desired
  state values as they are; then standardised with the training split's mean and standard
  deviation (a column that does not vary, like ``d_roll``, gets std 1);
- targets: scaled to [0, 1] by the training split's min and max per output (the sigmoid's range);
  :meth:`Surrogate.predict` returns norms in their own units.

File: one ``.npz`` (numpy's zip of arrays, read with ``allow_pickle=False``), holding every
layer's weight and bias, the normalisation arrays, and a JSON header (architecture, column
names) as bytes. Loading it runs no pickle and no code from the file, and checks it first
(quad.surrogate.model_file: sizes before allocation, keys, shapes, finite values).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import torch
from torch import nn

from quad.columns import INPUT_COLUMNS, NORM_COLUMNS
from quad.store.io import atomic_path
from quad.surrogate.model_file import FORMAT, check_member, read_arrays

N_LOG_INPUTS = 12                           # the first 12 inputs are Q weights, fed as log(Q)


def build_network(n_in: int, n_out: int, hidden_layers: int, hidden_units: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    width = n_in
    for _ in range(hidden_layers):
        layers += [nn.Linear(width, hidden_units), nn.ReLU()]
        width = hidden_units
    layers += [nn.Linear(width, n_out), nn.Sigmoid()]
    return nn.Sequential(*layers)


@dataclasses.dataclass
class Normalisation:
    """input_mean, input_std (24,) of the transformed inputs; target_min, target_scale (13,)."""

    input_mean: np.ndarray
    input_std: np.ndarray
    target_min: np.ndarray
    target_scale: np.ndarray

    @staticmethod
    def fit(inputs: np.ndarray, targets: np.ndarray) -> Normalisation:
        """From raw training inputs (N, 24) and targets (N, 13)."""
        x = transform_inputs(inputs)
        std = x.std(axis=0)
        lo, hi = targets.min(axis=0), targets.max(axis=0)
        return Normalisation(input_mean=x.mean(axis=0), input_std=np.where(std > 1e-9, std, 1.0),
                             target_min=lo, target_scale=np.where(hi - lo > 1e-12, hi - lo, 1.0))


def transform_inputs(inputs: np.ndarray) -> np.ndarray:
    """Raw inputs (..., 24) -> (log Q, desired state) (..., 24)."""
    inputs = np.asarray(inputs, dtype=float)
    if np.any(inputs[..., :N_LOG_INPUTS] <= 0):
        raise ValueError("Q weights must be positive (the network sees log Q)")
    return np.concatenate([np.log(inputs[..., :N_LOG_INPUTS]), inputs[..., N_LOG_INPUTS:]], axis=-1)


class NormalisedModel:
    """What every surrogate shares (one network, the train stage's ensemble, the refinement's): a
    Normalisation, its tensors, and the maps between norms and the scaled outputs; a subclass gives
    ``scaled_from_log_q(log_q (N, 12), desired (N, 12)) -> scaled (N, 13)``, differentiable."""

    def __init__(self, norm: Normalisation):
        self.norm = norm
        self._mean = torch.as_tensor(norm.input_mean, dtype=torch.float32)
        self._std = torch.as_tensor(norm.input_std, dtype=torch.float32)
        self._min = torch.as_tensor(norm.target_min, dtype=torch.float32)
        self._scale = torch.as_tensor(norm.target_scale, dtype=torch.float32)

    def normalised(self, log_q: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        """The network's input (N, 24): (log Q, desired state) standardised."""
        return (torch.cat([log_q, desired], dim=-1) - self._mean) / self._std

    def scaled_from_log_q(self, log_q: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def unscale(self, scaled: torch.Tensor) -> torch.Tensor:
        return scaled * self._scale + self._min

    def scale(self, norms: np.ndarray) -> np.ndarray:
        return (np.asarray(norms, dtype=float) - self.norm.target_min) / self.norm.target_scale

    def predict(self, inputs: np.ndarray) -> np.ndarray:
        """Raw inputs (N, 24) (Q, desired state) -> norms (N, 13) (12 elements + composite)."""
        x = torch.as_tensor(transform_inputs(inputs), dtype=torch.float32)
        with torch.no_grad():
            out = self.unscale(self.scaled_from_log_q(x[:, :N_LOG_INPUTS], x[:, N_LOG_INPUTS:]))
        return out.numpy().astype(float)


class Surrogate(NormalisedModel):
    """The trained network with its normalisation; predicts norms in their units. INPUTS, OUTPUTS: the
    columns of its file's header (a subclass with other columns: quad.surrogate.robust_model)."""

    INPUTS: tuple[str, ...] = INPUT_COLUMNS
    OUTPUTS: tuple[str, ...] = NORM_COLUMNS

    def __init__(self, network: nn.Sequential, norm: Normalisation, *, hidden_layers: int, hidden_units: int):
        super().__init__(norm)
        self.network = network.eval()
        self.hidden_layers = hidden_layers
        self.hidden_units = hidden_units

    def scaled_from_log_q(self, log_q: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        """Differentiable: log Q (N, 12), desired state (N, 12) -> scaled outputs (N, 13) in [0, 1]."""
        return self.network(self.normalised(log_q, desired))

    def save(self, path: str | Path) -> None:
        header = {"format": FORMAT, "inputs": list(self.INPUTS), "outputs": list(self.OUTPUTS),
                  "hidden_layers": self.hidden_layers, "hidden_units": self.hidden_units}
        arrays = {f"param/{name}": t.detach().numpy() for name, t in self.network.state_dict().items()}
        arrays.update({f"norm/{f.name}": getattr(self.norm, f.name) for f in dataclasses.fields(Normalisation)})
        arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez(f, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> Surrogate:
        """Read and check a model file; ModelFileError (a ValueError) names the file and the problem."""
        return cls.from_arrays(read_arrays(path), str(path))

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], where: str, *, prefix: str = "") -> Surrogate:
        """One network from checked arrays (keys under ``prefix``, for files holding several)."""
        header = check_member(arrays, where, inputs=list(cls.INPUTS), outputs=list(cls.OUTPUTS), prefix=prefix)
        network = build_network(len(cls.INPUTS), len(cls.OUTPUTS), header["hidden_layers"], header["hidden_units"])
        head = f"{prefix}param/"
        network.load_state_dict({k[len(head):]: torch.as_tensor(v, dtype=torch.float32)
                                 for k, v in arrays.items() if k.startswith(head)})
        norm = Normalisation(**{f.name: arrays[f"{prefix}norm/{f.name}"].astype(float)
                                for f in dataclasses.fields(Normalisation)})
        return cls(network, norm, hidden_layers=header["hidden_layers"], hidden_units=header["hidden_units"])
