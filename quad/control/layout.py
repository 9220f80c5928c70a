"""Packed buffers declared once, as tables of (name, shape[, dtype]); everything else is derived.

A compiled call costs about 90 ns per array argument just to unbox it (measured here), so the
arrays a tick passes around live in a few buffers, each one numpy structured record (a (1,)
array of :func:`record_dtype`): its size, its Python views (:func:`views`) and the kernels'
field access (``o = obs[0]; o.R_WB``: numba reads record fields by name, at the offsets of the
same dtype) all come from the table below, so a field is added, resized or moved in one place.

Shapes are tuples of ints and ``"nv"`` (the model's generalised velocities). dtype FLOAT by
default; INT for ticks and indices; FLAG for a bool kept as 0/1 uint8 (numba's records hold no
bool arrays; :func:`views` shows it as a bool array over the same bytes). Records are packed
in table order without padding; flags come last in every table so that every float and int
field stays 8-byte aligned.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

FLOAT, INT, FLAG = np.dtype(np.float64), np.dtype(np.int64), np.dtype(np.uint8)

Table = tuple[tuple, ...]

# What the controller reads each tick (quad.control.types.Observation, same names and shapes).
OBSERVATION: Table = (
    ("rpy", (3,)), ("R_WB", (3, 3)), ("p_base_W", (3,)), ("v_base_W", (3,)), ("w_W", (3,)), ("q", (12,)),
    ("qd", (12,)), ("p_foot_W", (4, 3)), ("v_foot_W", (4, 3)), ("J_leg_W", (4, 3, 3)), ("J_base_W", (4, 3, 6)),
    ("qvel_base", (6,)), ("p_hip_W", (4, 3)), ("tau_bias", (12,)), ("M", ("nv", "nv")), ("h", ("nv",)),
    ("J_foot_W", (4, 3, "nv")), ("qvel", ("nv",)),
)
# One tick's outputs (quad.control.locomotion.TickBuffers).
TICK: Table = (
    ("state", (12,)), ("reference", (12,)), ("com_W", (3,)), ("tau_Nm", (12,)), ("forces_W", (4, 3)),
    ("forces_mpc_W", (4, 3)), ("p_foot_des_W", (4, 3)), ("v_foot_des_W", (4, 3)), ("foothold_W", (4, 3)),
    ("qd_plan", (12,)), ("qdd", ("nv",)), ("since_touchdown", (4,), INT), ("contact", (4,), FLAG),
)
# What the controller remembers between ticks (quad.control.locomotion.ControllerState).
MEMORY: Table = (
    ("p_xy_des_W", (2,)), ("yaw_des_rad", ()), ("forces_W", (4, 3)), ("liftoff_W", (4, 3)),
    ("was_contact", (4,), FLAG),
)


def entries(table: Table) -> tuple[tuple[str, tuple, np.dtype], ...]:
    """(name, shape, dtype) of every field, the dtype filled in."""
    return tuple((e[0], tuple(e[1]), np.dtype(e[2]) if len(e) > 2 else FLOAT) for e in table)


def names(table: Table) -> tuple[str, ...]:
    return tuple(e[0] for e in table)


def shape_of(shape: tuple, nv: int) -> tuple[int, ...]:
    """A table shape with ``"nv"`` resolved."""
    return tuple(nv if d == "nv" else int(d) for d in shape)


def record_dtype(table: Table, nv: int = 0) -> np.dtype:
    """The packed (C-ordered, unpadded) record of ``table`` for nv generalised velocities."""
    return np.dtype([(name, dt, shape_of(shape, nv)) for name, shape, dt in entries(table)])


def size_bytes(table: Table, nv: int = 0) -> int:
    """Bytes of one record: the fields' sizes summed, in table order (no padding)."""
    return sum(math.prod(shape_of(shape, nv)) * dt.itemsize for _, shape, dt in entries(table))


def new_record(table: Table, nv: int = 0) -> np.ndarray:
    """A zeroed (1,) structured array of :func:`record_dtype`: the buffer a kernel takes."""
    return np.zeros(1, record_dtype(table, nv))


def views(record: np.ndarray) -> dict[str, np.ndarray]:
    """Every field of a (1,) record as a view of its memory, by name: shaped as in the table (a
    scalar field 0-d), FLAG fields as bool."""
    out = {}
    for name in record.dtype.names:
        field = record[name].reshape(record.dtype[name].shape)
        out[name] = field.view(np.bool_) if field.dtype == FLAG else field
    return out


def filled(table: Table, values: Mapping[str, object], nv: int = 0) -> np.ndarray:
    """A record of ``table`` holding ``values`` (every field by name, none other)."""
    expected = set(names(table))
    if set(values) != expected:
        raise ValueError(f"layout: fields {sorted(expected ^ set(values))} missing or unknown")
    record = new_record(table, nv)
    for name, view in views(record).items():
        view[...] = values[name]
    return record


def is_view_of(array: np.ndarray | None, field: np.ndarray) -> bool:
    """Whether ``array`` is exactly ``field``'s memory (same start, shape and strides)."""
    return (array is not None and array.shape == field.shape and array.strides == field.strides
            and array.__array_interface__["data"][0] == field.__array_interface__["data"][0])
