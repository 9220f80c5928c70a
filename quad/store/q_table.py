"""Q schedule tables (the optimise stage's Parquet): checked before they are used, and the schedule they define.

A Q schedule is one row per velocity node: ``node_vx``, ``node_vy`` (m/s) and the 12 weights
``q_*``. :func:`check_q_table` refuses, with one line naming the table and the problem: missing
columns or columns of other than float or integer numbers (a Decimal too), zero rows, non-finite or
missing node coordinates, a node given twice, nodes that do not fill a full grid (a hole), and
weights that are not finite and positive or above quad.config.fields.Q_MAX (the one bound on Q).
:func:`read_q_table` reads the file first (:func:`read_table`: a folder, a missing or non-Parquet file: one line).
:class:`QSchedule` is the Q a table gives at any command (log Q interpolated between its nodes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from quad.columns import Q_COLUMNS
from quad.config.fields import Q_MAX, STATE_NAMES, short
from quad.store.io import read_parquet_input

NODE_COLUMNS = ("node_vx", "node_vy")
GRID_INDEX_COLUMNS = ("ix", "iy")
MAX_BYTES = 1 << 28       # a Q schedule is one row per grid node (a tuned Q table one per node and tuner): kilobytes


def read_table(path: str | Path, what: str) -> pl.DataFrame:
    """A small Parquet table (a Q schedule, the baselines' tuned Q); ValueError names the file, ``what``
    it should be, and the problem (a folder, a device, too large, missing, not Parquet)."""
    # a regular file of at most MAX_BYTES (InputFileError, a ValueError, otherwise): never blocks
    return read_parquet_input(path, what=what, max_bytes=MAX_BYTES)


def read_q_table(path: str | Path, *, grid_index: bool = False) -> pl.DataFrame:
    """The checked Q table of a Parquet file; ValueError names the file and the problem. With
    ``grid_index``, it must also carry the integer node indices ix, iy (GRID_INDEX_COLUMNS: the grid
    stage's, which the optimise stage's table keeps), as the stages that sort by them need."""
    table = read_table(path, "Q schedule")
    check_q_table(table, str(path))
    if grid_index:
        missing = [c for c in GRID_INDEX_COLUMNS if c not in table.columns]
        if missing:
            raise ValueError(f"{path}: Q schedule table lacks the grid index columns {missing} (the optimise "
                             "stage's table has them)")
        bad = [c for c in GRID_INDEX_COLUMNS if not table.schema[c].is_integer()]
        if bad:
            raise ValueError(f"{path}: column {bad[0]} holds {table.schema[bad[0]]}, not integers (a grid index)")
    return table


def check_q_table(table: pl.DataFrame, where: str) -> None:
    """Raise ValueError (one line, starting with ``where``) if ``table`` is not a full, finite Q grid."""
    missing = [c for c in (*NODE_COLUMNS, *Q_COLUMNS) if c not in table.columns]
    if missing:
        raise ValueError(f"{where}: Q schedule table lacks columns {missing}")
    for c in (*NODE_COLUMNS, *Q_COLUMNS):
        dtype = table.schema[c]
        if not (dtype.is_float() or dtype.is_integer()):     # Decimal is numeric but not a float path
            raise ValueError(f"{where}: column {c} holds {dtype}, not floating-point or integer numbers")
    if table.height == 0:
        raise ValueError(f"{where}: Q schedule has no rows")
    nodes = table.select(pl.col(c).cast(pl.Float64) for c in NODE_COLUMNS).to_numpy()
    bad = np.flatnonzero(~np.all(np.isfinite(nodes), axis=1))
    if bad.size:
        raise ValueError(f"{where}: row {bad[0]} has a non-finite node ({short(tuple(nodes[bad[0]]))})")
    first_row: dict[tuple[float, float], int] = {}
    for i, (vx, vy) in enumerate(nodes.tolist()):
        if (vx, vy) in first_row:
            raise ValueError(f"{where}: node ({vx:g}, {vy:g}) appears twice (rows {first_row[(vx, vy)]} and {i})")
        first_row[(vx, vy)] = i
    vx_axis, vy_axis = np.unique(nodes[:, 0]), np.unique(nodes[:, 1])
    if vx_axis.size * vy_axis.size != table.height:
        hole = next((a, b) for a in vx_axis.tolist() for b in vy_axis.tolist() if (a, b) not in first_row)
        raise ValueError(f"{where}: {table.height} rows do not form a {vx_axis.size} x {vy_axis.size} grid "
                         f"(no node at ({hole[0]:g}, {hole[1]:g}))")
    q = table.select(pl.col(c).cast(pl.Float64) for c in Q_COLUMNS).to_numpy()
    ok = np.isfinite(q) & (q > 0)
    if not ok.all():
        i, j = (int(v[0]) for v in np.nonzero(~ok))
        raise ValueError(f"{where}: Q weights must be finite and positive, "
                         f"row {i} has {Q_COLUMNS[j]} = {float(q[i, j])!r}")
    above = q > Q_MAX
    if above.any():
        i, j = (int(v[0]) for v in np.nonzero(above))
        raise ValueError(f"{where}: Q weights must be at most {Q_MAX:g} (the bound of every Q), "
                         f"row {i} has {Q_COLUMNS[j]} = {float(q[i, j])!r}")


class QSchedule:
    """Q for any commanded velocity: bilinear interpolation of log Q between the optimised nodes.

    Commands outside the grid take the nearest edge's values. Built from the optimise stage's
    table (node_vx, node_vy, q_*); ``schedule(command)`` with command (2,) gives Q (12,).
    """

    def __init__(self, table: pl.DataFrame, where: str = "Q schedule"):
        check_q_table(table, where)
        self.vx = np.unique(table["node_vx"].to_numpy())
        self.vy = np.unique(table["node_vy"].to_numpy())
        self.log_q = np.full((self.vx.size, self.vy.size, 12), np.nan)
        ix = np.searchsorted(self.vx, table["node_vx"].to_numpy())
        iy = np.searchsorted(self.vy, table["node_vy"].to_numpy())
        q = table.select(Q_COLUMNS).to_numpy()
        self.log_q[ix, iy] = np.log(q)

    @staticmethod
    def load(path) -> QSchedule:
        return QSchedule(read_q_table(path), str(path))

    def __call__(self, command: np.ndarray) -> np.ndarray:
        return np.exp(self.log_q_at(command))

    def log_q_at(self, command: np.ndarray) -> np.ndarray:
        """(12,) log Q at the command (vx, vy): bilinear between the four nodes around it."""
        vx, vy = (float(v) for v in command)
        fx, i0, i1 = bracket(self.vx, vx)
        fy, j0, j1 = bracket(self.vy, vy)
        g = self.log_q
        return ((1 - fx) * (1 - fy) * g[i0, j0] + fx * (1 - fy) * g[i1, j0] + (1 - fx) * fy * g[i0, j1]
                + fx * fy * g[i1, j1])

    def as_dict(self, command: np.ndarray) -> dict[str, float]:
        return dict(zip(STATE_NAMES, self(command).tolist(), strict=True))

    def q_max(self) -> np.ndarray:
        """(12,) the largest weight of each element over the nodes: every Q the schedule gives lies below
        it (log Q is interpolated between nodes, a convex combination)."""
        return np.exp(self.log_q.max(axis=(0, 1)))


def bracket(axis: np.ndarray, value: float) -> tuple[float, int, int]:
    """(fraction, lower index, upper index) of value on a sorted axis, clamped to its ends."""
    if axis.size == 1 or value <= axis[0]:
        return 0.0, 0, 0
    if value >= axis[-1]:
        return 0.0, axis.size - 1, axis.size - 1
    i = int(np.searchsorted(axis, value, side="right")) - 1
    return (value - axis[i]) / (axis[i + 1] - axis[i]), i, i + 1
