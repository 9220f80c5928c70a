"""Stage `baselines`: equal-budget tuners of Q at each node's exact command (quad.methods.tuners).

Nodes: every pair of baselines.nodes_vx_mps x nodes_vy_mps (grid nodes), the paper's validation
commands first (then vx, vy order); BO runs at the first baselines.bo_nodes of them (its GP fit per
trial is the cost; 0: all). Tuners: ``dataset_best`` (the grid stage's best standing rollout of the
node: no new rollouts) and ``random``, ``cmaes``, ``bo`` with baselines.budget rollouts each.

Rollouts: the validation's rollout (quad.study.validate.simulate: its initial-condition noise,
duration) with seeds of their own: evaluation e of tuner t at node n runs the simulator seeded by
(baselines.seed, n, t, e), so a tuner optimises the composite the validation measures, on seeds the
validation never uses. All (node, tuner) pairs advance in rounds; a round's rollouts go through the
collection's executor (collect.executor: the local pool or Ray, one Ray session for all rounds;
baselines.workers), so results do not depend on the executor or the worker count.

Logging and resume: round r's rollouts are simulated by the collection's machinery
(quad.store.shards.simulate_jobs: MCAP shards plus an index, verified and resumable) into
``evaluations/round-NNNNN/``; the composite of each is read back from its shard as the dataset
stage does (quad.study.dataset.shard_rows). A rerun replays the tuners (deterministic given
the values told) round by round; finished rounds are kept and only what is missing is simulated,
so a run killed at any point and rerun gives the uninterrupted run's tables. The folder carries a
fingerprint of the params and code; under another one it is a stale cache and is removed first.
A rollout that errors (no steps) is told ERROR_COMPOSITE.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import polars as pl

from quad.columns import Q_COLUMNS
from quad.config import Params
from quad.config.commands import check_stage_commands
from quad.methods.tuners import Tuner, make_tuner
from quad.parallel import ExecutorSpec, executor_spec, ray_session
from quad.sampling import derive_seed
from quad.sim.disturbance_draw import DisturbanceDraw
from quad.store.io import read_stamp, write_text_atomic
from quad.store.rollout_jobs import RolloutJob, rollout_fingerprint, work_fingerprint
from quad.store.shards import simulate_jobs
from quad.study.dataset import ShardJob, shard_rows
from quad.study.validate import paper_node_commands, validation_params

TUNER_INDEX = {"dataset_best": 0, "random": 1, "cmaes": 2, "bo": 3}
SHARDS_PER_ROUND = 8            # a round's rollouts in at most 8 shards: parallel on the workers
ERROR_COMPOSITE = 1e3           # told for a rollout that errored (no steps): worse than any composite seen


def nodes_for(params: Params) -> list[tuple[float, float]]:
    """The tuned commands: the paper's first (those in the set), then the rest in (vx, vy) order."""
    check_stage_commands(params, "baselines.")
    b = params.baselines
    every = [(round(float(x), 9), round(float(y), 9)) for x in b.nodes_vx_mps for y in b.nodes_vy_mps]
    paper = [c for c in ((round(x, 9), round(y, 9)) for x, y in paper_node_commands(params)) if c in every]
    return paper + [c for c in sorted(every) if c not in paper]


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """One tuner rollout: Q (12,) at command, seeded by (seed, node, tuner, evaluation)."""

    params: Params
    node: int
    tuner: str
    evaluation: int
    command: tuple[float, float]
    q: tuple[float, ...]


NOMINAL_TAG = 0xBA5E
"""The last key of a nominal tuner rollout's seed (the robust study's tuners use their own)."""


@dataclasses.dataclass(frozen=True)
class TunerRollouts:
    """How a tuner's evaluation is simulated: the params it runs under, its duration, the tag of its
    seeds and, for the robust study, draw(node, evaluation) -> its disturbance (None: nominal)."""

    params: Params
    duration_s: float
    seed_tag: int = NOMINAL_TAG
    draw: Callable[[int, int], DisturbanceDraw] | None = None
    stage: str = "baselines"


def evaluation_seed(params: Params, node: int, tuner: str, evaluation: int, tag: int = NOMINAL_TAG) -> int:
    return derive_seed(params.baselines.seed, node, TUNER_INDEX[tuner], evaluation, tag)


def tuners_for(params: Params, n_nodes: int, budget: int | None = None) -> dict[tuple[int, str], Tuner]:
    """Every (node, tuner) of baselines.tuners but dataset_best, with baselines.budget (or ``budget``) each."""
    b = params.baselines
    budget = b.budget if budget is None else budget
    out = {}
    for node in range(n_nodes):
        for name in b.tuners:
            if name == "dataset_best" or (name == "bo" and b.bo_nodes and node >= b.bo_nodes):
                continue
            seed = derive_seed(b.seed, node, TUNER_INDEX[name])
            out[(node, name)] = make_tuner(name, budget=budget, q_range=b.q_range, seed=seed, batch=b.batch,
                                           population=b.cmaes_population, sigma=b.cmaes_sigma,
                                           startup=b.bo_startup_trials)
    return out


def fingerprint(params: Params) -> str:
    """Hash of the params (but worker counts), the robot's files and the code that simulates a rollout."""
    p = dataclasses.replace(params, baselines=dataclasses.replace(params.baselines, workers=0),
                            validate=dataclasses.replace(params.validate, workers=0))
    return hashlib.sha256(f"{p!r}|{work_fingerprint(params)}".encode()).hexdigest()


def prepare_folder(folder: Path, params: Params) -> None:
    """Keep the evaluations of an earlier run of the same params and code; remove any other."""
    stamp = folder / "fingerprint.txt"
    mine = fingerprint(params)
    if folder.is_dir() and read_stamp(stamp) != mine:
        shutil.rmtree(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if not stamp.is_file():
        write_text_atomic(stamp, mine + "\n")


def _simulate_round(params: Params, jobs: list[Evaluation], folder: Path, spec: ExecutorSpec,
                    rollouts: TunerRollouts) -> list[tuple[float, bool]]:
    """(composite, fell) of each job, simulated into ``folder`` (MCAP shards + index) or kept from it."""
    vp = rollouts.params
    rjobs = [RolloutJob(rollout_id=i, q=j.q, vx=j.command[0], vy=j.command[1],
                        sim_seed=evaluation_seed(params, j.node, j.tuner, j.evaluation, rollouts.seed_tag),
                        duration_s=rollouts.duration_s,
                        disturbance=None if rollouts.draw is None else rollouts.draw(j.node, j.evaluation))
             for i, j in enumerate(jobs)]
    shard_size = max(1, math.ceil(len(rjobs) / SHARDS_PER_ROUND))
    index = simulate_jobs(vp, rjobs, folder, spec=spec, shard_size=shard_size, log=lambda line: None,
                          stage=rollouts.stage).index
    fp = rollout_fingerprint(vp)
    out: dict[int, tuple[float, bool]] = {}
    stepped = index.filter(pl.col("status") != "error")
    for (shard,), part in stepped.group_by(["shard"], maintain_order=True):
        rows = shard_rows(ShardJob(folder / shard, vp, fp, tuple(part.iter_rows(named=True))))
        out.update({r["rollout_id"]: (r["e_composite"], r["fell"]) for r in rows})
    return [out.get(i, (ERROR_COMPOSITE, False)) for i in range(len(jobs))]


def run_baselines(params: Params, grid: pl.DataFrame, out_dir: str | Path, *, log=print
                  ) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Tune every (node, tuner); (table: node_vx, node_vy, tuner, q_* (12), best_composite_seen,
    rollouts_used; curves: node_vx, node_vy, tuner, rollouts, best_so_far)."""
    folder = Path(out_dir) / "evaluations"
    prepare_folder(folder, params)
    nodes = nodes_for(params)
    tuners = tuners_for(params, len(nodes))
    spec = executor_spec(params.collect, params.baselines.workers)
    rollouts = TunerRollouts(validation_params(params), params.validate.duration_s)
    with ray_session(spec):                        # one Ray session for all rounds
        return tune_nodes(params, grid, nodes, tuners, folder, spec, log, rollouts, lambda composite, fell, node:
                          composite)


def tune_nodes(params: Params, grid: pl.DataFrame | None, nodes: list[tuple[float, float]],
               tuners: dict[tuple[int, str], Tuner], folder: Path, spec: ExecutorSpec, log, rollouts: TunerRollouts,
               score: Callable[[float, bool, int], float]) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Advance every (node, tuner) in rounds until each has used its budget; each evaluation simulated
    as ``rollouts`` says and told score(composite, fell, node). grid: the dataset_best rows' source
    (None: no dataset_best). Returns (tuned table, best-so-far curves) as run_baselines."""
    b = params.baselines
    told = {key: 0 for key in tuners}
    curves: dict[tuple[int, str], list[float]] = {key: [] for key in tuners}
    round_index = 0
    while any(t.remaining > 0 for t in tuners.values()):
        asks = {key: t.ask() for key, t in tuners.items() if t.remaining > 0}
        jobs = []
        for (node, name), log_q in asks.items():
            for j, x in enumerate(log_q):
                q = tuple(np.clip(np.exp(x), b.q_range[0], b.q_range[1]).tolist())
                jobs.append(Evaluation(params, node, name, told[(node, name)] + j, nodes[node], q))
        results = _simulate_round(params, jobs, folder / f"round-{round_index:05d}", spec, rollouts)
        values = dict(enumerate(results))
        k = 0
        for key, log_q in asks.items():
            y = np.array([score(*values[k + j], key[0]) for j in range(len(log_q))])
            k += len(log_q)
            tuners[key].tell(log_q, y)
            told[key] += len(log_q)
            for v in y:
                curves[key].append(min(float(v), curves[key][-1]) if curves[key] else float(v))
        round_index += 1
        if round_index % 10 == 0:
            log(f"{rollouts.stage}: round {round_index}, {sum(told.values())} rollouts")
    rows, curve_rows = [], []
    for node, command in enumerate(nodes):
        if grid is not None and "dataset_best" in params.baselines.tuners:
            best = _dataset_best(grid, command)
            if best is None:
                log(f"baselines: dataset_best has no standing rollout at node {command} (no row)")
            else:
                rows.append(best)
        for name in params.baselines.tuners:
            t = tuners.get((node, name))
            if t is None:
                continue
            log_q, best = t.best()
            rows.append({"node_vx": command[0], "node_vy": command[1], "tuner": name,
                         **dict(zip(Q_COLUMNS, np.clip(np.exp(log_q), *b.q_range).tolist(), strict=True)),
                         "best_composite_seen": best, "rollouts_used": told[(node, name)]})
            curve_rows += [{"node_vx": command[0], "node_vy": command[1], "tuner": name, "rollouts": i + 1,
                            "best_so_far": v} for i, v in enumerate(curves[(node, name)])]
    schema = {"node_vx": pl.Float64, "node_vy": pl.Float64, "tuner": pl.String, **{c: pl.Float64 for c in Q_COLUMNS},
              "best_composite_seen": pl.Float64, "rollouts_used": pl.Int64}
    curve_schema = {"node_vx": pl.Float64, "node_vy": pl.Float64, "tuner": pl.String, "rollouts": pl.Int64,
                    "best_so_far": pl.Float64}
    return pl.DataFrame(rows, schema=schema), pl.DataFrame(curve_rows, schema=curve_schema)


def _dataset_best(grid: pl.DataFrame, command: tuple[float, float]) -> dict | None:
    """The grid stage's best standing rollout at the node (None if it has none)."""
    row = grid.filter((pl.col("node_vx") - command[0]).abs() < 1e-6)
    row = row.filter((pl.col("node_vy") - command[1]).abs() < 1e-6)
    if row.height != 1 or row["best_rollout_id"][0] is None:
        return None
    r = row.row(0, named=True)
    return {"node_vx": command[0], "node_vy": command[1], "tuner": "dataset_best",
            **{c: r[f"best_{c}"] for c in Q_COLUMNS}, "best_composite_seen": r["best_e_composite"],
            "rollouts_used": 0}


def mean_curves(curves: pl.DataFrame) -> pl.DataFrame:
    """Best-so-far averaged over nodes: tuner, rollouts, best_so_far_mean (for the DVC plot)."""
    return (curves.group_by("tuner", "rollouts").agg(pl.col("best_so_far").mean().alias("best_so_far_mean"),
                                                    pl.len().alias("nodes"))
            .sort("tuner", "rollouts"))


def plot_curves(curves: pl.DataFrame, path: str | Path, *, network_rollouts: int | None = None,
                network_composite: float | None = None) -> None:
    """Mean best-so-far composite against rollouts used, one line per tuner (log x); the network's
    validated mean composite at these nodes drawn at its own total budget, if given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    for name in curves["tuner"].unique(maintain_order=True).to_list():
        c = mean_curves(curves.filter(pl.col("tuner") == name))
        ax.plot(c["rollouts"], c["best_so_far_mean"], label=f"{name} ({c['nodes'].max()} nodes)")
    if network_rollouts and network_composite is not None and math.isfinite(network_composite):
        ax.plot([network_rollouts], [network_composite], "k*", ms=10, label="network (collection's rollouts)")
    ax.set_xscale("log")
    ax.set_xlabel("rollouts used")
    ax.set_ylabel("best composite so far (mean over nodes)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)
