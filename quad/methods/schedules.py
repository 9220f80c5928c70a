"""The Q schedules a paired comparison runs (stages `profiles` and `robustness`).

Besides the optimise stage's schedule (method ``optimised``, always run), a section's ``schedules``
field names more methods that give a Q per command:

- ``refined``: the refine stage's schedule (data/refined_q.parquet, the optimise stage's table format);
- a tuner of baselines.tuners: the equal-budget tuner's Q at the tuned nodes (data/baselines/tuned_q.parquet,
  one row per (tuned node, tuner)), made a schedule by :class:`quad.store.q_table.QSchedule`: bilinear in
  log Q between the tuned nodes (the baselines.nodes_vx_mps x nodes_vy_mps grid, non-uniform rectilinear),
  the nearest edge's Q outside it. A schedule needs Q at every tuned node: a tuner that did not tune them
  all (``bo`` with baselines.bo_nodes, ``dataset_best`` where a node had no standing rollout) is refused
  with one line naming the field.

A table given as ``-`` (none) leaves its methods out (the report names the methods that ran).
"""

from __future__ import annotations

import polars as pl

from quad.columns import Q_COLUMNS
from quad.compare.paired_runs import OPTIMISED
from quad.config import ConfigError, Params
from quad.store.q_table import NODE_COLUMNS, QSchedule, read_q_table, read_table

REFINED = "refined"
"""The method name of the refine stage's Q schedule."""


def read_optional_q_table(path: str) -> pl.DataFrame | None:
    """The checked Q table at path, None for ``-``."""
    return None if path == "-" else read_q_table(path)


def read_tuned(path: str) -> pl.DataFrame | None:
    """The baselines stage's tuned Q table (node_vx, node_vy, tuner, q_* ...), None for ``-``."""
    if path == "-":
        return None
    table = read_table(path, "the baselines' tuned Q table")
    missing = [c for c in (*NODE_COLUMNS, "tuner", *Q_COLUMNS) if c not in table.columns]
    if missing:
        raise ValueError(f"{path}: the baselines' tuned Q table lacks columns {missing}")
    return table


def tuner_schedule(params: Params, tuned: pl.DataFrame, tuner: str, field: str) -> QSchedule:
    """The schedule of one tuner's rows: log-Q bilinear between its tuned nodes, clamped at the edges.

    tuned: the baselines' table; ConfigError (one line naming ``field``) when the tuner has no Q at
    some node of baselines.nodes_vx_mps x nodes_vy_mps.
    """
    rows = tuned.filter(pl.col("tuner") == tuner)
    b = params.baselines
    want = {(round(float(x), 9), round(float(y), 9)) for x in b.nodes_vx_mps for y in b.nodes_vy_mps}
    have = {(round(float(x), 9), round(float(y), 9)) for x, y in rows.select(NODE_COLUMNS).iter_rows()}
    if not want <= have:
        hole = min(want - have)
        raise ConfigError(f"{field}: tuner {tuner!r} has Q at {len(want & have)} of the {len(want)} tuned nodes "
                          f"(baselines.nodes_vx_mps x nodes_vy_mps; none at ({hole[0]:g}, {hole[1]:g})): "
                          "a schedule interpolates between every node")
    inside = [(round(float(x), 9), round(float(y), 9)) in want for x, y in rows.select(NODE_COLUMNS).iter_rows()]
    rows = rows.filter(pl.Series(inside, dtype=pl.Boolean))
    return QSchedule(rows.select(*NODE_COLUMNS, *Q_COLUMNS), f"{field}: tuner {tuner!r}")


def schedules_for(params: Params, field: str, names: tuple[str, ...], optimised: pl.DataFrame,
                  refined: pl.DataFrame | None, tuned: pl.DataFrame | None) -> dict[str, QSchedule]:
    """{method: schedule}: optimised first, then the names of ``field`` (profiles.schedules or
    robustness.schedules) whose table was given (None: ``-``, those methods left out)."""
    out = {OPTIMISED: QSchedule(optimised)}
    for name in names:
        if name == REFINED:
            if refined is not None:
                out[name] = QSchedule(refined, f"{field}: refined")
        elif tuned is not None:
            out[name] = tuner_schedule(params, tuned, name, field)
    return out


def load_schedules(params: Params, field: str, names: tuple[str, ...], optimised_path: str, refined_path: str,
                   tuned_path: str) -> dict[str, QSchedule]:
    """:func:`schedules_for` from the files a stage is given (``-`` for the refined or tuned table: none)."""
    return schedules_for(params, field, names, read_q_table(optimised_path), read_optional_q_table(refined_path),
                         read_tuned(tuned_path))
