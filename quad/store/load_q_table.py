"""Q schedules over (command, load): the adaptive_tune stage's table (data/adaptive_q.parquet).

One row per (velocity node, load level): ``node_vx``, ``node_vy`` (m/s), ``load_kg`` (the payload
the Q was tuned for) and the 12 weights ``q_*``. Every load level holds a full velocity grid, the
same grid at every level (quad.store.q_table.check_q_table per level). :class:`LoadQSchedule` gives
Q at any (command, load): trilinear in log Q (bilinear over the grid, as quad.store.q_table.QSchedule,
then linear between the two load levels around the load), each coordinate clamped to its ends.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from quad.columns import Q_COLUMNS
from quad.config.fields import STATE_NAMES
from quad.store.q_table import NODE_COLUMNS, QSchedule, bracket, check_q_table, read_table

LOAD_COLUMN = "load_kg"


def is_load_table(table: pl.DataFrame) -> bool:
    """True when a Q table is over (command, load): it has a load_kg column."""
    return LOAD_COLUMN in table.columns


def check_load_q_table(table: pl.DataFrame, where: str) -> None:
    """Raise ValueError (one line, starting with ``where``) unless every load level is a full, finite
    Q grid over the same velocity nodes and the loads are finite and non-negative."""
    if LOAD_COLUMN not in table.columns:
        raise ValueError(f"{where}: a (command, load) Q schedule needs a {LOAD_COLUMN} column")
    if not (table.schema[LOAD_COLUMN].is_float() or table.schema[LOAD_COLUMN].is_integer()) or table.height == 0:
        raise ValueError(f"{where}: column {LOAD_COLUMN} must hold numbers, in at least one row")
    loads = table[LOAD_COLUMN].cast(pl.Float64).to_numpy()
    if not np.all(np.isfinite(loads)) or np.any(loads < 0):
        raise ValueError(f"{where}: {LOAD_COLUMN} must be finite and >= 0, got {np.unique(loads).tolist()}")
    grid = None
    for load in np.unique(loads):
        level = table.filter(pl.col(LOAD_COLUMN).cast(pl.Float64) == load)
        check_q_table(level, f"{where} (load {load:g} kg)")
        nodes = sorted(level.select(pl.col(c).cast(pl.Float64) for c in NODE_COLUMNS).rows())
        if grid is None:
            grid = nodes
        elif nodes != grid:
            raise ValueError(f"{where}: load {load:g} kg has other velocity nodes than load {loads.min():g} kg "
                             "(every level must hold the same grid)")


def read_load_q_table(path: str | Path) -> pl.DataFrame:
    """The checked (command, load) Q table of a Parquet file; ValueError names the file and the problem."""
    table = read_table(path, "Q schedule over (command, load)")
    check_load_q_table(table, str(path))
    return table


class LoadQSchedule:
    """Q (12,) at (command (2,), load kg): trilinear in log Q between the table's nodes, clamped at the
    ends of each axis. ``loads`` (L,): the load levels; one QSchedule per level."""

    def __init__(self, table: pl.DataFrame, where: str = "Q schedule over (command, load)"):
        check_load_q_table(table, where)
        self.loads = np.unique(table[LOAD_COLUMN].cast(pl.Float64).to_numpy())
        self.levels = [QSchedule(table.filter(pl.col(LOAD_COLUMN).cast(pl.Float64) == load)
                                 .select(*NODE_COLUMNS, *Q_COLUMNS), f"{where} (load {load:g} kg)")
                       for load in self.loads]

    @staticmethod
    def load(path: str | Path) -> LoadQSchedule:
        return LoadQSchedule(read_load_q_table(path), str(path))

    def __call__(self, command: np.ndarray, load_kg: float) -> np.ndarray:
        f, i0, i1 = bracket(self.loads, float(load_kg))
        low = self.levels[i0].log_q_at(command)
        if f == 0.0:
            return np.exp(low)
        return np.exp((1.0 - f) * low + f * self.levels[i1].log_q_at(command))

    def as_dict(self, command: np.ndarray, load_kg: float) -> dict[str, float]:
        return dict(zip(STATE_NAMES, self(command, load_kg).tolist(), strict=True))

    def q_max(self) -> np.ndarray:
        """(12,) the largest weight of each element over every node and level (a bound on every Q given)."""
        return np.max([level.q_max() for level in self.levels], axis=0)
