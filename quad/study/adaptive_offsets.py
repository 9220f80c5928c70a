"""Stage `adaptive_tune`, adaptive.tune.method ``simulation``: Q over (command, load) as the fixed robust
schedule times one log-Q offset per load level, each offset tuned by CMA-ES in simulation.

The law: Q(v, L) = Q_robust(v) * exp(delta_L), delta_L (12,) the same at every command, delta_0 = 0 (the
unloaded robot runs the robust schedule itself). Why not through the surrogate: tuned through it at a
known load, the schedule lost to the fixed one, while the simulator found Q 14-15 % better than it at
10 kg (docs/adaptive.md, "Is there anything to adapt?"); per grid node and level the simulator is out
of the budget, one offset per level is 12 numbers and transfers across commands (studies/load_offset.py).

At each level L > 0 of adaptive.tune.loads_kg, CMA-ES (the ``cmaes`` package; start 0, step
adaptive.tune.sigma, adaptive.tune.population candidates a generation, adaptive.tune.generations
generations, seeded by adaptive.tune.seed) minimises over delta_L

    mean_(c, j) C(Q_robust(c) exp(delta_L)) / C(Q_robust(c)) + fall rate
        + robust.tune.penalty_weight relu(mean e_pz / mean e_pz,manual - 1 - robust.tune.height_margin)^2

over adaptive.tune.seeds rollouts at each command c of adaptive.tune.commands_* (kept away from the
validated commands), every rollout carrying L at the offset of its seed j (uniform in
robust.disturbances.payload's box), of adaptive.validate.duration_s with its initial joint noise; the
same seeds for every candidate and for the robust and manual baselines (common random numbers). With
adaptive.tune.load_input ``estimate`` (the default) each candidate's rollouts follow the schedule over
(command, load) at the online estimate, as deployed, the levels tuned in turn (tune_offsets);
``known``: Q_robust(c) exp(delta_L) from the first tick. C is the study's composite (held error after a
fall); the height guard is robust_tune's, against the manual Q's height error at the same load. The
answer per level is the best candidate told.

Every generation's values are appended to a journal (one JSON line per level and generation); a rerun
replays the journal (CMA-ES asks the same candidates given its seed and the values told) and simulates
only what is missing, so an interrupted stage resumes.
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
from quad.compare.paired_runs import Run, run_all, table, with_noise
from quad.config import Params, q_from_set
from quad.config.commands import check_stage_commands
from quad.parallel import executor_spec, ray_session
from quad.sampling import derive_seed
from quad.sim.disturbance import with_disturbance
from quad.sim.disturbance_draw import payload_offset_in_box_B_m
from quad.store.io import DATA_MAX_BYTES, input_sha256
from quad.store.load_q_table import LOAD_COLUMN, LoadQSchedule
from quad.store.q_table import GRID_INDEX_COLUMNS, NODE_COLUMNS, QSchedule
from quad.store.rollout_jobs import work_fingerprint
from quad.study.journal import append_journal, read_journal

OFFSET_STREAM = 23
"""SeedSequence stream of a tuning seed's payload offset, after adaptive.tune.seed."""
SEED_TAG = 0xAD07
"""The last key of a tuning rollout's simulator seed (apart from every validation's)."""
ROBUST, MANUAL = "robust", "manual"


def tuning_commands(params: Params) -> list[tuple[float, float]]:
    check_stage_commands(params, "adaptive.tune.")
    t = params.adaptive.tune
    return [(float(x), float(y)) for x, y in zip(t.commands_vx_mps, t.commands_vy_mps, strict=True)]


def payload_offset_B_m(params: Params, j: int) -> tuple[float, float, float]:
    """Tuning seed j's payload offset (trunk frame, m), uniform in robust.disturbances.payload's box."""
    return payload_offset_in_box_B_m(params.robust.disturbances.payload, [params.adaptive.tune.seed, j, OFFSET_STREAM])


def tuning_runs(params: Params, load_kg: float,
                qs: Callable[[tuple[float, float]], dict[str, np.ndarray | LoadQSchedule]]) -> list[Run]:
    """Every (command, seed, candidate) rollout at one load; qs(command) -> {name: Q (12,), constant over
    the rollout, or a schedule over (command, load), which the rollout follows at the online estimate}."""
    t, v = params.adaptive.tune, params.adaptive.validate
    base = with_noise(params, v.initial_joint_noise_rad)
    runs = []
    for command in tuning_commands(params):
        for j in range(t.seeds):
            loaded = with_disturbance(base, payload_kg=load_kg, payload_offset_B_m=payload_offset_B_m(params, j))
            labels = (("load_kg", load_kg), ("vx", command[0]), ("vy", command[1]))
            for name, q in qs(command).items():
                how = {"load_schedule": q} if isinstance(q, LoadQSchedule) else {"q": tuple(float(x) for x in q)}
                runs.append(Run(params=loaded, method=name, seed_index=j, seed=derive_seed(t.seed, j, SEED_TAG),
                                duration_s=v.duration_s, labels=labels, command=command, **how))
    return runs


def offset_value(rows: pl.DataFrame, robust: pl.DataFrame, manual: pl.DataFrame, params: Params) -> float:
    """The objective of the module docstring for one candidate's rows at one load (each frame: one row
    per (command, seed), as table() gives them)."""
    key = ["vx", "vy", "seed_index"]
    ratio = rows.sort(key)["e_composite"].to_numpy() / robust.sort(key)["e_composite"].to_numpy()
    t = params.robust.tune
    height = float(rows["e_pz"].mean()) / float(manual["e_pz"].mean())
    return float(ratio.mean() + rows["fell"].mean() + t.penalty_weight * max(0.0, height - 1.0 - t.height_margin) ** 2)


def fingerprint(params: Params, robust_q: str | Path) -> str:
    """Hash of the params (but adaptive.tune.workers), of the code that simulates a rollout and of the
    robust schedule's bytes: a journal of other inputs is never replayed."""
    p = dataclasses.replace(params, adaptive=dataclasses.replace(
        params.adaptive, tune=dataclasses.replace(params.adaptive.tune, workers=0)))
    h = hashlib.sha256(f"{p!r}|{work_fingerprint(params)}".encode())
    h.update(bytes.fromhex(input_sha256(robust_q, what="input of adaptive_tune", max_bytes=DATA_MAX_BYTES)))
    return h.hexdigest()


def tune_offsets(params: Params, robust_table: pl.DataFrame, *, journal: Path | None = None,
                 log: Callable[[str], None] = print) -> tuple[dict[float, np.ndarray], dict]:
    """({load_kg: delta (12,)} for every level, 0 included; metrics per level). robust_table: the fixed
    robust schedule's Q table (node_vx, node_vy, ix, iy, q_*).

    adaptive.tune.load_input ``known``: every candidate's rollouts run Q_robust(c) exp(delta_L) from the
    first tick, as if the load were known; all levels are tuned side by side. ``estimate``: they run
    the schedule over (command, load) that the stage writes, at the online estimate, as adaptive_validate
    and ``quad sim --q-schedule`` do; the levels are tuned one after the other, increasing, each
    candidate's schedule holding the offsets already tuned below it (while the estimate rises to L it
    passes through them) and clamped at L above."""
    import cmaes

    t = params.adaptive.tune
    robust = QSchedule(robust_table)
    levels = [float(load) for load in t.loads_kg if load > 0]
    manual_q = q_from_set(params, MANUAL)
    spec = executor_spec(params.collect, t.workers)
    done = read_journal(journal, (("load_kg", float), ("generation", int)))
    quiet = lambda line: None  # noqa: E731
    best: dict[float, tuple[float, np.ndarray]] = {}

    def tune(batch: list[float], candidate: Callable[[float, np.ndarray], Callable]) -> None:
        """CMA-ES over the levels of batch, side by side; candidate(load, delta) -> qs of tuning_runs."""
        cma = {load: cmaes.CMA(mean=np.zeros(len(Q_COLUMNS)), sigma=t.sigma,
                               seed=derive_seed(t.seed, levels.index(load)), population_size=t.population)
               for load in batch}
        best.update({load: (math.inf, np.zeros(len(Q_COLUMNS))) for load in batch})
        for g in range(t.generations):
            asked = {load: [opt.ask() for _ in range(opt.population_size)] for load, opt in cma.items()}
            todo = [load for load in batch if (load, g) not in done]
            made = {load: [candidate(load, x) for x in asked[load]] for load in todo}   # once per candidate
            runs = [r for load in todo for r in tuning_runs(
                params, load, lambda c, fs=made[load]: {str(i): f(c) for i, f in enumerate(fs)})]
            frame = table(run_all(runs, spec, log=quiet)) if runs else None
            for load in batch:
                if (load, g) in done:
                    values = done[(load, g)]
                else:
                    at = frame.filter(pl.col("load_kg") == load)
                    b = base.filter(pl.col("load_kg") == load)
                    robust_rows, manual_rows = (b.filter(pl.col("method") == m) for m in (ROBUST, MANUAL))
                    values = [offset_value(at.filter(pl.col("method") == str(i)), robust_rows, manual_rows, params)
                              for i in range(len(asked[load]))]
                    append_journal(journal, {"load_kg": load, "generation": g, "values": values})
                cma[load].tell(list(zip(asked[load], values, strict=True)))
                i = int(np.argmin(values))
                if values[i] < best[load][0]:
                    best[load] = (values[i], asked[load][i].copy())
            log(f"adaptive_tune: generation {g + 1}/{t.generations}: best objective "
                + ", ".join(f"{load:g} kg {best[load][0]:.4f}" for load in batch))

    with ray_session(spec):
        baseline_runs = [r for load in levels for r in tuning_runs(
            params, load, lambda c: {ROBUST: robust(np.array(c)), MANUAL: manual_q})]
        base = table(run_all(baseline_runs, spec, log=quiet))
        if t.load_input == "known":
            tune(levels, lambda load, x: lambda c: robust(np.array(c)) * np.exp(x))
        else:
            for load in levels:
                below = {0.0: np.zeros(len(Q_COLUMNS)), **{low: best[low][1] for low in levels if low < load}}
                tune([load], lambda load, x, below=below: _constant(
                    LoadQSchedule(offset_table(robust_table, {**below, load: x}), "candidate schedule")))
    deltas = {0.0: np.zeros(len(Q_COLUMNS)), **{load: best[load][1] for load in levels}}
    metrics = {f"{load:g} kg": {"objective": best[load][0], "q_factor": np.exp(best[load][1]).tolist()}
               for load in levels}
    return deltas, metrics


def _constant(schedule: LoadQSchedule) -> Callable[[tuple[float, float]], LoadQSchedule]:
    """The same schedule at every command (it reads the command itself)."""
    return lambda c: schedule


def offset_table(robust_table: pl.DataFrame, deltas: dict[float, np.ndarray]) -> pl.DataFrame:
    """The schedule over (command, load): at each level (increasing), the robust table's nodes
    (node_vx, node_vy, and ix, iy where it has them) and Q times exp(delta), with load_kg; what
    LoadQSchedule reads."""
    nodes = robust_table.select(c for c in (*NODE_COLUMNS, *GRID_INDEX_COLUMNS) if c in robust_table.columns)
    q = robust_table.select(Q_COLUMNS).to_numpy()
    levels = []
    for load in sorted(deltas):
        scaled = q * np.exp(deltas[load])[None, :]
        levels.append(nodes.with_columns(*(pl.Series(c, scaled[:, k]) for k, c in enumerate(Q_COLUMNS)),
                                         pl.lit(float(load)).alias(LOAD_COLUMN)))
    return pl.concat(levels)
