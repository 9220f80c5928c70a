"""Stage `adaptive_tune`: a Q schedule over (command, load), through the robust surrogate.

At each level L of adaptive.tune.loads_kg, the robust_tune stage's problem (quad.study.robust_tune:
robust.tune's objective, guards against the manual Q, smoothness over the grid) on draws that carry
the payload L: robust.tune's draws (:func:`quad.study.robust_tune.tune_draws`, common random numbers:
the same friction and pushes at every level) with the payload of each draw set to L at an offset
drawn from robust.disturbances.payload's box (:func:`load_draws`; at L = 0 no payload and no offset).
The surrogate is robust_tune's (data/robust_model.npz), so that the fixed robust schedule and this
one differ only in what the draws carry. Its payload input is the true payload of the rollouts it
learnt from; at run time the schedule reads the online estimate (quad.sim.load_tracking), and
adaptive_validate measures the two against each other (``adaptive_oracle``: the schedule at the
true payload).

The table (data/adaptive_q.parquet) is the robust_tune table of every level with a ``load_kg`` column:
quad.store.load_q_table.LoadQSchedule interpolates it (``quad sim --q-schedule``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import polars as pl

from quad.config import Params
from quad.store.load_q_table import LOAD_COLUMN
from quad.study.robust_tune import robust_tune, tune_draws
from quad.surrogate.robust_model import RobustSurrogate

OFFSET_STREAM = 19
"""SeedSequence stream of the draws' payload offsets, after robust.tune.seed."""


def load_draws(params: Params, load_kg: float) -> pl.DataFrame:
    """robust.tune's draws (DRAW_COLUMNS) with every payload set to load_kg (module docstring); the
    offsets are the same at every level."""
    draws = tune_draws(params)
    box = params.robust.disturbances.payload
    rng = np.random.default_rng(np.random.SeedSequence([params.robust.tune.seed, OFFSET_STREAM]))
    offsets = rng.uniform(box.offset_lo_B_m, box.offset_hi_B_m, size=(draws.height, 3)) * (load_kg > 0)
    return draws.with_columns(pl.lit(float(load_kg)).alias("payload_kg"),
                              *(pl.Series(f"payload_{axis}_B_m", offsets[:, i]) for i, axis in enumerate("xyz")))


def adaptive_tune(params: Params, model: RobustSurrogate, nominal_friction: float, *,
                  log: Callable[[str], None] = print) -> tuple[pl.DataFrame, dict]:
    """(the Q table over (command, load): robust_tune's columns and load_kg, level after level;
    metrics per level)."""
    tables, metrics = [], {}
    for load in params.adaptive.tune.loads_kg:
        table, m = robust_tune(params, model, nominal_friction, draws=load_draws(params, load), log=log,
                               tag=f"adaptive_tune: {load:g} kg")
        tables.append(table.with_columns(pl.lit(float(load)).alias(LOAD_COLUMN)))
        metrics[f"{load:g} kg"] = m
    return pl.concat(tables), {"levels": metrics}
