"""Stage `robust_offset`: the robust schedule times one log-Q offset, tuned by CMA-ES in simulation under
every condition of robust.validate, so that the schedule is better than the manual Q in each.

Why: through the robust surrogate, the schedule robust_tune writes is better than manual with the CI
above 0 in 8 and 7 of robust.validate's twelve conditions at its two commands; the surrogate blurs what
the strong pushes and the heaviest payload do to a Q (docs/robust.md, "What one Q can reach"). A Q that
is better than manual in every condition exists at each command, and twelve numbers tuned in the
simulator reach most of it (studies/robust_offset.py measured the same search before it was a stage).

The law: Q(v) = Q_robust(v) * exp(delta), delta (12,) the same at every command. CMA-ES (the
``cmaes`` package; start 0, step robust.offset.sigma, robust.offset.population candidates a
generation, robust.offset.generations generations, seeded by robust.offset.seed) minimises over delta

    objective(delta) + fall rate
        + robust.tune.penalty_weight relu(mean e_pz / mean e_pz,manual - 1 - robust.tune.height_margin)^2

where ``objective`` ``worst`` is the largest over the conditions of the mean composite ratio
C(Q_robust(c) exp(delta)) / C(manual) over commands c and seeds (``mean``: the mean ratio over every
row), on robust.offset.seeds rollouts per command of robust.offset.commands_* (kept away from
robust.validate's) and condition (quad.methods.robust_conditions: nominal, each payload, friction and
push level alone, and the two combined ones), of robust.validate.duration_s with its initial joint
noise; the
same seeds (apart from every validation's) and payload offsets for every candidate and for the
manual Q (common random numbers). C is the study's composite (a fall's: its held error). The answer
is the best candidate told. The height guard is robust_tune's margin over every rollout (as in the
study that measured it; a payload lowers both Q's trunks).

The conditions are the corners of robust.disturbances that robust_validate reports, so this tunes
against the validation's stress levels; the commands and seeds it tunes at are not the validation's.
Its rollouts come on top of the robust study's budget per grid node, so the equal-budget comparison
with the robust tuners (robust_validate's tuned nodes) is of robust_tune's schedule; the offset one is
reported beside it there.

Every generation's values are appended to a journal (quad.study.journal); a rerun replays it and
simulates only what is missing, so an interrupted stage resumes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import polars as pl

from quad.columns import Q_COLUMNS
from quad.compare.paired_runs import Run, run_all, table
from quad.config import Params, q_from_set
from quad.config.commands import check_stage_commands
from quad.methods.robust_conditions import condition_runs, conditions
from quad.parallel import executor_spec, ray_session
from quad.sampling import derive_seed
from quad.sim.disturbance_draw import payload_offset_in_box_B_m
from quad.store.io import DATA_MAX_BYTES, input_sha256
from quad.store.q_table import GRID_INDEX_COLUMNS, NODE_COLUMNS, QSchedule
from quad.store.rollout_jobs import work_fingerprint
from quad.study.journal import append_journal, read_journal

OFFSET_STREAM = 29
"""SeedSequence stream of a tuning seed's payload offset, after robust.offset.seed."""
SEED_TAG = 0x0FF5
"""The last key of a tuning rollout's simulator seed (apart from every validation's)."""
MANUAL = "manual"
KEY = ["condition", "vx", "vy", "seed_index"]


def tuning_commands(params: Params) -> list[tuple[float, float]]:
    check_stage_commands(params, "robust.offset.")
    o = params.robust.offset
    return [(float(x), float(y)) for x, y in zip(o.commands_vx_mps, o.commands_vy_mps, strict=True)]


def tuning_runs(params: Params, qs: Callable[[tuple[float, float]], dict[str, np.ndarray]]) -> list[Run]:
    """Every (condition, command, seed, candidate) rollout (robust_conditions.condition_runs); qs(command)
    -> {name: Q (12,)}. Seed j carries the same payload offset (uniform in robust.disturbances.payload's
    box) and push direction under every condition and for every candidate."""
    o = params.robust.offset
    return condition_runs(
        params, tuning_commands(params), o.seeds, lambda j: derive_seed(o.seed, j, SEED_TAG),
        lambda j: payload_offset_in_box_B_m(params.robust.disturbances.payload, [o.seed, j, OFFSET_STREAM]),
        lambda command: [(name, {"q": tuple(float(x) for x in q)}) for name, q in qs(command).items()])


def offset_value(rows: pl.DataFrame, manual: pl.DataFrame, params: Params) -> float:
    """The objective of the module docstring for one candidate's rows against the manual Q's (one row
    per (condition, command, seed) each, as table() gives them)."""
    mine, base = rows.sort(KEY), manual.sort(KEY)
    if mine.select(KEY).rows() != base.select(KEY).rows():
        raise ValueError("robust_offset: a candidate's rollouts are not paired with the manual Q's")
    ratio = mine.select("condition").with_columns(
        pl.Series("ratio", mine["e_composite"].to_numpy() / base["e_composite"].to_numpy()))
    if params.robust.offset.objective == "worst":
        core = float(ratio.group_by("condition").agg(pl.col("ratio").mean())["ratio"].max())
    else:
        core = float(ratio["ratio"].mean())
    t = params.robust.tune
    height = float(mine["e_pz"].mean()) / float(base["e_pz"].mean())
    return core + float(mine["fell"].mean()) + t.penalty_weight * max(0.0, height - 1.0 - t.height_margin) ** 2


def fingerprint(params: Params, robust_q: str | Path) -> str:
    """Hash of the params (but robust.offset.workers), of the code that simulates a rollout and of the
    robust schedule's bytes: a journal of other inputs is never replayed."""
    r = params.robust
    p = dataclasses.replace(params, robust=dataclasses.replace(r, offset=dataclasses.replace(r.offset, workers=0)))
    h = hashlib.sha256(f"{p!r}|{work_fingerprint(params)}".encode())
    h.update(bytes.fromhex(input_sha256(robust_q, what="input of robust_offset", max_bytes=DATA_MAX_BYTES)))
    return h.hexdigest()


def offset_table(robust_table: pl.DataFrame, delta: np.ndarray) -> pl.DataFrame:
    """The robust table's nodes (node_vx, node_vy, ix, iy) with every node's Q times exp(delta), q_*
    (robust_tune's predictions of its own Q are left out: they are not this Q's)."""
    scaled = robust_table.select(Q_COLUMNS).to_numpy() * np.exp(np.asarray(delta, dtype=float))[None, :]
    nodes = [c for c in (*NODE_COLUMNS, *GRID_INDEX_COLUMNS) if c in robust_table.columns]
    return robust_table.select(nodes).with_columns(
        *(pl.Series(c, scaled[:, k]) for k, c in enumerate(Q_COLUMNS)))


def tune_offset(params: Params, robust_table: pl.DataFrame, *, journal: Path | None = None,
                log: Callable[[str], None] = print) -> tuple[np.ndarray, dict]:
    """(delta (12,), metrics): the offset of the module docstring over the robust schedule's Q table
    (node_vx, node_vy, ix, iy, q_*), and its objective, Q factor and the candidates simulated."""
    import cmaes

    o = params.robust.offset
    robust = QSchedule(robust_table)
    spec = executor_spec(params.collect, o.workers)
    done = read_journal(journal, (("generation", int),))
    quiet = lambda line: None  # noqa: E731
    manual_q = q_from_set(params, MANUAL)
    opt = cmaes.CMA(mean=np.zeros(len(Q_COLUMNS)), sigma=o.sigma, seed=o.seed, population_size=o.population)
    best = (math.inf, np.zeros(len(Q_COLUMNS)))
    with ray_session(spec):
        manual_runs = tuning_runs(params, lambda c: {MANUAL: manual_q})
        manual = table(run_all(manual_runs, spec, log=quiet))
        simulated = len(manual_runs)
        for g in range(o.generations):
            xs = [opt.ask() for _ in range(opt.population_size)]
            values = done.get((g,))
            if values is None:
                runs = tuning_runs(params, lambda c, xs=xs: {str(i): robust(np.array(c)) * np.exp(x)
                                                             for i, x in enumerate(xs)})
                frame = table(run_all(runs, spec, log=quiet))
                simulated += len(runs)
                values = [offset_value(frame.filter(pl.col("method") == str(i)), manual, params)
                          for i in range(len(xs))]
                append_journal(journal, {"generation": g, "values": values})
            opt.tell(list(zip(xs, values, strict=True)))
            i = int(np.argmin(values))
            if values[i] < best[0]:
                best = (values[i], xs[i].copy())
            log(f"robust_offset: generation {g + 1}/{o.generations}: best objective {best[0]:.4f}")
    per_candidate = len(conditions(params)) * len(tuning_commands(params)) * o.seeds
    metrics = {"objective": best[0], "q_factor": np.exp(best[1]).tolist(),
               "rollouts": per_candidate * (1 + o.population * o.generations), "rollouts_simulated_this_run": simulated}
    return best[1], metrics
