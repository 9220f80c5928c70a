"""Command profiles: a commanded COM velocity that changes over time (held-out checks of the Q schedule).

A profile is a piecewise-linear table of knots (t_s, vx_mps, vy_mps), world frame, yaw held: the
command at time t is linear between the two knots around t, and holds the first (last) knot's value
before (after) them. Tables come from a CSV file (header ``t_s,vx_mps,vy_mps``) or a YAML file (a
list of mappings with those keys, or a mapping of those keys to equal-length lists), or are one of
the built-ins:

- ``ramp``: stand 1 s, ramp forward to 0.7 m/s over 3 s, hold 2 s, ramp back to 0 over 3 s, stand;
- ``steps``: a sequence of grid nodes, each held 1.5 s with 0.1 s transitions, that includes the
  paper's two validation commands (0.7, 0) and (0, 0.2);
- ``figure8``: the velocity of a figure-eight path (x = A sin wt, y = B sin 2wt) with peak speed
  0.6 m/s, one period in 8 s, sampled every 0.1 s; the reference yaw is held (the robot crabs).

All built-ins span 10 s. A malformed table raises :class:`ProfileError` with one line naming the
problem (the file, the column or the row).
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
import yaml

from quad.store.io import InputFileError, read_input_bytes

MAX_BYTES = 1 << 20
"""The largest profile file read (1 MiB): a table of knots is a few kilobytes."""

COLUMNS: tuple[str, ...] = ("t_s", "vx_mps", "vy_mps")
"""The columns of a profile table: time (s), commanded COM velocity x and y (m/s, world frame)."""


class ProfileError(ValueError):
    """A profile that cannot be used; the message names the problem in one line."""


@dataclasses.dataclass(frozen=True)
class CommandProfile:
    """A piecewise-linear command. time_s (K,) strictly increasing, >= 0; v_xy_mps (K, 2)."""

    name: str
    time_s: np.ndarray
    v_xy_mps: np.ndarray

    @property
    def end_s(self) -> float:
        """Time of the last knot (the command holds after it)."""
        return float(self.time_s[-1])

    def sample(self, t_s: np.ndarray) -> np.ndarray:
        """Commands (n, 2) at times t_s (n,): linear between knots, held outside them."""
        t = np.asarray(t_s, dtype=float)
        return np.stack([np.interp(t, self.time_s, self.v_xy_mps[:, k]) for k in range(2)], axis=-1)

    def __call__(self, t_s: float) -> np.ndarray:
        """The command (2,) at time t_s."""
        return self.sample(np.array([t_s]))[0]

    def check_within(self, duration_s: float) -> None:
        """Raise ProfileError when a knot lies beyond ``duration_s`` (it would never be reached)."""
        if self.end_s > duration_s + 1e-9:
            raise ProfileError(f"profile {self.name}: knot at t_s = {self.end_s:g} lies beyond the rollout's "
                               f"duration {duration_s:g} s")


def from_columns(name: str, t_s, vx_mps, vy_mps) -> CommandProfile:
    """A validated profile from three equal-length sequences; ProfileError names the first problem."""
    cols = {}
    for col, values in zip(COLUMNS, (t_s, vx_mps, vy_mps), strict=True):
        try:
            cols[col] = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise ProfileError(f"profile {name}: column {col} holds a value that is not a number") from None
        if cols[col].ndim != 1:
            raise ProfileError(f"profile {name}: column {col} is not a list of numbers")
    lengths = {c: v.size for c, v in cols.items()}
    if len(set(lengths.values())) != 1:
        raise ProfileError(f"profile {name}: columns have different lengths {lengths}")
    if lengths["t_s"] == 0:
        raise ProfileError(f"profile {name}: has no rows")
    for col, values in cols.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ProfileError(f"profile {name}: row {bad[0] + 1}: {col} = {float(values[bad[0]])!r} is not finite")
    t = cols["t_s"]
    if t[0] < 0:
        raise ProfileError(f"profile {name}: row 1: t_s = {t[0]:g} is negative")
    steps = np.flatnonzero(np.diff(t) <= 0)
    if steps.size:
        i = steps[0] + 1
        raise ProfileError(f"profile {name}: row {i + 1}: t_s = {t[i]:g} does not come after {t[i - 1]:g} "
                           f"(times must be strictly increasing)")
    return CommandProfile(name, t, np.stack([cols["vx_mps"], cols["vy_mps"]], axis=1))


def load_profile(path: str | Path) -> CommandProfile:
    """A profile from a CSV (header t_s,vx_mps,vy_mps) or YAML file; ProfileError on any problem."""
    path = Path(path)
    try:  # a regular file, checked before it is opened: a FIFO or a device never blocks
        data = read_input_bytes(path, what="profile", max_bytes=MAX_BYTES)
    except InputFileError as exc:
        raise ProfileError(f"profile {exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProfileError(f"profile {path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})"
                           ) from None
    if path.suffix.lower() in (".yaml", ".yml"):
        return from_columns(str(path), *_yaml_columns(path, text))
    if path.suffix.lower() == ".csv":
        return from_columns(str(path), *_csv_columns(path, text))
    raise ProfileError(f"profile {path}: not a .csv, .yaml or .yml file")


def _csv_columns(path: Path, text: str) -> list[list[str]]:
    reader = csv.DictReader(text.splitlines())
    header = [h.strip() for h in (reader.fieldnames or [])]
    for col in COLUMNS:
        if col not in header:
            raise ProfileError(f"profile {path}: missing column {col} (header: {','.join(header) or 'none'})")
    rows = [{k.strip(): v for k, v in row.items() if k is not None} for row in reader]
    return [[_number(path, r.get(col), col, i) for i, r in enumerate(rows)] for col in COLUMNS]


def _yaml_columns(path: Path, text: str) -> list[list]:
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ProfileError(f"profile {path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if isinstance(raw, dict):
        for col in COLUMNS:
            if col not in raw:
                raise ProfileError(f"profile {path}: missing column {col}")
            if not isinstance(raw[col], list):
                raise ProfileError(f"profile {path}: column {col} is not a list of numbers")
        return [[_number(path, v, col, i) for i, v in enumerate(raw[col])] for col in COLUMNS]
    if isinstance(raw, list) and all(isinstance(r, dict) for r in raw):
        for i, row in enumerate(raw):
            for col in COLUMNS:
                if col not in row:
                    raise ProfileError(f"profile {path}: row {i + 1}: missing column {col}")
        return [[_number(path, r[col], col, i) for i, r in enumerate(raw)] for col in COLUMNS]
    raise ProfileError(f"profile {path}: expected a list of rows or a mapping of the columns {', '.join(COLUMNS)}")


def _number(path: Path, value, col: str, i: int) -> float:
    if isinstance(value, bool):
        raise ProfileError(f"profile {path}: row {i + 1}: {col} = {value!r} is not a number")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ProfileError(f"profile {path}: row {i + 1}: {col} = {value!r} is not a number") from None


# ----------------------------------------------------------------------------- built-ins


def ramp() -> CommandProfile:
    """Stand, forward up to 0.7 m/s, back to standing (10 s)."""
    return from_columns("ramp", [0.0, 1.0, 4.0, 6.0, 9.0, 10.0], [0.0, 0.0, 0.7, 0.7, 0.0, 0.0], [0.0] * 6)


STEP_NODES_MPS: tuple[tuple[float, float], ...] = (
    (0.0, 0.0), (0.3, 0.0), (0.7, 0.0), (0.3, 0.2), (0.0, 0.2), (-0.3, 0.0))
"""The grid nodes of ``steps`` in order; (0.7, 0) and (0, 0.2) are the paper's validation commands."""


def steps(*, hold_s: float = 1.5, transition_s: float = 0.1) -> CommandProfile:
    """Each node of STEP_NODES_MPS held ``hold_s``, joined by ``transition_s`` ramps; then standing."""
    t, v = [0.0], [STEP_NODES_MPS[0]]
    for node in (*STEP_NODES_MPS[1:], (0.0, 0.0)):
        t += [t[-1] + hold_s, t[-1] + hold_s + transition_s]
        v += [v[-1], node]
    t.append(10.0)
    v.append((0.0, 0.0))
    arr = np.array(v)
    return from_columns("steps", t, arr[:, 0], arr[:, 1])


def figure8(*, peak_speed_mps: float = 0.6, period_s: float = 8.0, start_s: float = 1.0,
            sample_s: float = 0.1) -> CommandProfile:
    """Velocity of x = A sin(wt), y = (A/2) sin(2wt), scaled to peak speed ``peak_speed_mps``, one
    period from ``start_s`` (standing before, and after until 10 s)."""
    w = 2.0 * math.pi / period_s
    tau = np.arange(0.0, period_s + sample_s / 2, sample_s)
    vx, vy = np.cos(w * tau), np.cos(2.0 * w * tau)          # A w = 1, (A/2)(2w) = 1 before scaling
    scale = peak_speed_mps / float(np.max(np.hypot(vx, vy)))
    # Start and end from standing: blend in and out over the first and last 0.5 s.
    blend = np.clip(np.minimum(tau, period_s - tau) / 0.5, 0.0, 1.0)
    t = np.concatenate([[0.0], start_s + tau, [10.0]])
    return from_columns("figure8", t, np.concatenate([[0.0], scale * blend * vx, [0.0]]),
                        np.concatenate([[0.0], scale * blend * vy, [0.0]]))


BUILTINS = {"ramp": ramp, "steps": steps, "figure8": figure8}
"""The built-in profiles by name."""


def resolve(spec: str, duration_s: float | None = None) -> CommandProfile:
    """A built-in profile by name, or one loaded from a file; checked to fit ``duration_s`` if given."""
    profile = BUILTINS[spec]() if spec in BUILTINS else _load_named(spec)
    if duration_s is not None:
        profile.check_within(duration_s)
    return profile


def _load_named(spec: str) -> CommandProfile:
    if not Path(spec).suffix:
        raise ProfileError(f"profile {spec}: neither a built-in ({', '.join(BUILTINS)}) nor a .csv/.yaml file")
    return load_profile(spec)
