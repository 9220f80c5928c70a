"""Reading a surrogate model file (.npz) without trusting it: every size checked before it is allocated.

A model file is numpy's zip of ``.npy`` arrays (quad.surrogate.network). :func:`read_arrays`
opens it as a plain zip: the members must be stored (not compressed: no zip bombs), their sizes
must add up within the file, each ``.npy`` header is parsed (numpy's safe header reader) and its
shape and dtype must account for exactly the member's bytes before the array is built, and the
zip's CRCs are checked on reading. :func:`check_member` then checks one network's arrays: the JSON
header (format, columns, architecture within the bounds of params' ``train`` section), the exact
set of weight keys and their shapes, and that every weight and normalisation value is finite.
An ensemble file holding several networks calls :func:`check_member` once per member (``prefix``).

Every problem raises :class:`ModelFileError` with one line naming the file and the problem.
"""

from __future__ import annotations

import dataclasses
import os
import zipfile
from pathlib import Path

import numpy as np
from numpy.lib import format as npy_format

from quad.config import TrainConfig
from quad.config.fields import short
from quad.store.io import InputFileError, open_input_file, parse_json

FORMAT = "quad-surrogate-1"
MAX_MEMBERS = 4096
MAX_HEADER_BYTES = 1 << 16
MAX_FILE_BYTES = 1 << 36
"""The largest model file read (64 GiB): train's bounds allow 32 layers of 8192 units, 17 GB in float64."""
DTYPES = (np.dtype("<f4"), np.dtype("<f8"), np.dtype("u1"))
NORM_SHAPES = {"input_mean": "inputs", "input_std": "inputs", "target_min": "outputs", "target_scale": "outputs"}


class ModelFileError(ValueError):
    """A model file that cannot be used; the message names the file and the problem."""


def read_arrays(path: str | Path) -> dict[str, np.ndarray]:
    """Every array of an .npz file by name (without ``.npy``), sizes checked before allocation."""
    path = Path(path)
    try:  # a regular file (a folder, a FIFO, a device: one line, never opened), read through one open file
        f = open_input_file(path, what="model file", max_bytes=MAX_FILE_BYTES)
    except InputFileError as exc:
        raise ModelFileError(str(exc)) from None
    try:
        with f:
            size = os.fstat(f.fileno()).st_size
            if size == 0:
                raise ModelFileError(f"{path}: empty file, not a model file")
            if not zipfile.is_zipfile(f):
                raise ModelFileError(f"{path}: not a surrogate model file (not a zip archive: truncated or another "
                                     "format)")
            with zipfile.ZipFile(f) as zf:
                infos = zf.infolist()
                _check_directory(path, infos, size)
                return {info.filename[:-len(".npy")]: _read_member(path, zf, info) for info in infos}
    except ModelFileError:
        raise
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read model file ({exc.strerror or exc})") from None
    except (zipfile.BadZipFile, ValueError, EOFError) as exc:
        raise ModelFileError(f"{path}: corrupt model file ({short(str(exc), 100, quote=False)})") from None


def _check_directory(path: Path, infos: list[zipfile.ZipInfo], size: int) -> None:
    if not infos:
        raise ModelFileError(f"{path}: empty archive, not a model file")
    if len(infos) > MAX_MEMBERS:
        raise ModelFileError(f"{path}: {len(infos)} arrays (at most {MAX_MEMBERS})")
    total = 0
    for info in infos:
        if not info.filename.endswith(".npy"):
            raise ModelFileError(f"{path}: member {short(info.filename)} is not a .npy array")
        if info.compress_type != zipfile.ZIP_STORED or info.compress_size != info.file_size:
            raise ModelFileError(f"{path}: member {short(info.filename)} is compressed (model files are stored)")
        total += info.file_size
    if total > size:
        raise ModelFileError(f"{path}: its directory declares {total} bytes of arrays in a {size}-byte file")


def _read_member(path: Path, zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    name = short(info.filename)
    with zf.open(info) as f:
        version = npy_format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = npy_format.read_array_header_1_0(f)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = npy_format.read_array_header_2_0(f)
        else:
            raise ModelFileError(f"{path}: member {name}: unknown .npy version {version}")
        if dtype not in DTYPES:
            raise ModelFileError(f"{path}: member {name}: dtype {short(str(dtype))} (expected float32, float64, uint8)")
        count = 1
        for n in shape:
            count *= int(n)
        data_bytes = info.file_size - f.tell()
        if count * dtype.itemsize != data_bytes:
            raise ModelFileError(f"{path}: member {name}: header declares shape {short(shape)} "
                                 f"({count * dtype.itemsize} bytes) but holds {data_bytes} bytes")
        data = f.read(data_bytes)  # zipfile checks the member's CRC at its end
    if len(data) != data_bytes:
        raise ModelFileError(f"{path}: member {name}: truncated")
    return np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C").copy()


def layer_shapes(n_in: int, n_out: int, hidden_layers: int, hidden_units: int) -> dict[str, tuple[int, ...]]:
    """The state-dict keys and shapes of quad.surrogate.network.build_network's network."""
    widths = [n_in] + [hidden_units] * hidden_layers + [n_out]
    shapes = {}
    for k in range(hidden_layers + 1):
        shapes[f"{2 * k}.weight"] = (widths[k + 1], widths[k])
        shapes[f"{2 * k}.bias"] = (widths[k + 1],)
    return shapes


def _bound(name: str) -> tuple[int, int]:
    meta = {f.name: f.metadata for f in dataclasses.fields(TrainConfig)}[name]
    return int(meta["lo"]), int(meta["hi"])


def check_member(arrays: dict[str, np.ndarray], where: str, *, inputs: list[str], outputs: list[str],
                 prefix: str = "") -> dict:
    """Check one network's arrays (keys ``{prefix}header``, ``{prefix}param/...``, ``{prefix}norm/...``).

    Returns the JSON header. ``inputs``/``outputs``: the column names this code expects.
    """
    raw = arrays.get(f"{prefix}header")
    if raw is None:
        raise ModelFileError(f"{where}: no {prefix}header array (not a surrogate model file)")
    if raw.dtype != np.uint8 or raw.ndim != 1 or raw.size > MAX_HEADER_BYTES:
        raise ModelFileError(f"{where}: {prefix}header is not a JSON text of at most {MAX_HEADER_BYTES} bytes")
    try:
        header = parse_json(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ModelFileError(f"{where}: {prefix}header is not JSON ({short(str(exc), 80, quote=False)})") from None
    if not isinstance(header, dict):
        raise ModelFileError(f"{where}: {prefix}header is not a JSON object")
    if header.get("format") != FORMAT:
        raise ModelFileError(f"{where}: format {short(header.get('format'))}, expected {FORMAT!r}")
    if header.get("inputs") != inputs or header.get("outputs") != outputs:
        raise ModelFileError(f"{where}: trained on other columns than this code's")
    for key in ("hidden_layers", "hidden_units"):
        lo, hi = _bound(key)
        value = header.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise ModelFileError(f"{where}: header {key} {short(value)} is not an integer in [{lo}, {hi}]")
    expected = {f"{prefix}param/{k}": s for k, s in
                layer_shapes(len(inputs), len(outputs), header["hidden_layers"], header["hidden_units"]).items()}
    expected.update({f"{prefix}norm/{k}": (len(inputs) if n == "inputs" else len(outputs),)
                     for k, n in NORM_SHAPES.items()})
    mine = {k for k in arrays if k.startswith(f"{prefix}param/") or k.startswith(f"{prefix}norm/")}
    missing, extra = sorted(set(expected) - mine), sorted(mine - set(expected))
    if missing or extra:
        what = f"lacks {short(missing[0])}" if missing else f"has an unexpected array {short(extra[0])}"
        raise ModelFileError(f"{where}: {what} (for {header['hidden_layers']} x {header['hidden_units']} units)")
    for key, shape in expected.items():
        a = arrays[key]
        if a.dtype.kind != "f" or a.shape != shape:
            raise ModelFileError(f"{where}: {key} has shape {a.shape} {a.dtype}, expected {shape} float")
        if not np.all(np.isfinite(a)):
            raise ModelFileError(f"{where}: {key} holds non-finite values ({int(np.sum(~np.isfinite(a)))} of {a.size})")
    for key in ("input_std", "target_scale"):
        if np.any(arrays[f"{prefix}norm/{key}"] <= 0):
            raise ModelFileError(f"{where}: {prefix}norm/{key} must be positive")
    return header
