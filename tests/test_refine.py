"""The refine stage: the loop on a synthetic problem, its proposals, determinism, resume, bad params."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import torch
import yaml
from tiny_config import REPO, tiny_raw
from torch import nn

from quad.columns import NORM_COLUMNS, Q_COLUMNS, desired_state
from quad.config import params_from_dict
from quad.methods.refine import refine_loop
from quad.methods.refine_propose import diverse_select
from quad.study.optimise import optimise
from quad.surrogate.bootstrap import fine_tune
from quad.surrogate.ensemble import Ensemble
from quad.surrogate.network import Normalisation, build_network

LO, HI = float(np.log(0.1)), float(np.log(100.0))
RNG = np.random.default_rng(7)
A = np.zeros(12)
A[[0, 4, 9]] = 1.0                                # three elements matter (roll, py, vx), as a few do in Q
M0 = RNG.uniform(LO + 2.0, HI - 2.0, 12)          # minimum at zero command (ln Q)
B = RNG.uniform(-1.5, 1.5, (12, 2))               # how the minimum moves with (vx, vy)


def true_minimum(command: np.ndarray) -> np.ndarray:
    return M0 + command @ B.T


def synthetic(log_q: np.ndarray, command: np.ndarray) -> np.ndarray:
    """A smooth bowl (pseudo-Huber: quadratic near its minimum, linear far away), minimum 1 at true_minimum."""
    u = (log_q - true_minimum(command)) / 0.7
    return 1.0 + (A * (np.sqrt(1.0 + u**2) - 1.0)).sum(axis=-1)


def _features(x: torch.Tensor) -> torch.Tensor:
    u, v = x[:, :12], x[:, 21:23]
    return torch.cat([torch.ones_like(u[:, :1]), u, u**2, u * v[:, :1], u * v[:, 1:], v, v**2], dim=1)


class Poly(nn.Module):
    """A quadratic-in-ln-Q model whose minimum moves linearly with the command: composite only."""

    def __init__(self):
        super().__init__()
        self.w = nn.Parameter(torch.zeros(1 + 4 * 12 + 4))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c = _features(x) @ self.w
        return torch.cat([torch.zeros((len(x), 12)), c[:, None]], dim=1)


NORM = Normalisation(np.zeros(24), np.ones(24), np.zeros(13), np.ones(13))


def ridge(ensemble: Ensemble, inputs: np.ndarray, targets: np.ndarray, round_index: int) -> Ensemble:
    """Each member: ridge regression on its bootstrap resample (seeded by round and member), weighted toward
    low composites (a local fit where the optimum is, as model-based optimisers weight their data)."""
    x = torch.as_tensor(np.concatenate([np.log(inputs[:, :12]), inputs[:, 12:]], axis=1), dtype=torch.float64)
    f = _features(x).numpy()
    members = []
    for i in range(len(ensemble.members)):
        pick = np.random.default_rng([round_index + 1, i]).integers(0, len(f), len(f))
        y = targets[pick, -1]
        weight = np.exp(-(y - y.min()) / (0.5 * y.std()))[:, None]   # fit hardest where the composite is low
        fw = f[pick] * weight
        w = np.linalg.solve(fw.T @ f[pick] + 1e-3 * np.eye(f.shape[1]), fw.T @ y)
        m = Poly()
        m.w.data = torch.as_tensor(w, dtype=torch.float32)
        members.append(m)
    return Ensemble(members, NORM)


PARAMS = params_from_dict(tiny_raw())
CMDS = np.array([(vx, vy) for vx in (-0.6, 0.0, 0.6) for vy in (-0.6, 0.0, 0.6)])
DESIRED = np.stack([desired_state(PARAMS, vx, vy) for vx, vy in CMDS])
GRID = pl.DataFrame({"node_vx": CMDS[:, 0], "node_vy": CMDS[:, 1], "ix": np.repeat([0, 1, 2], 3),
                     "iy": np.tile([0, 1, 2], 3), "n_rollouts": np.zeros(9, dtype=np.int64)}).with_columns(
    *(pl.lit(np.nan).alias(f"best_{c}") for c in (*Q_COLUMNS, *NORM_COLUMNS)))
OPT = dataclasses.replace(PARAMS.optimise, objective="composite", iterations=300, learning_rate=0.05,
                          smoothness_weight=0.0)
CFG = dataclasses.replace(PARAMS.refine, rounds=3, per_node=4, kappa=0.5, objective="composite", ensemble=4,
                          random_starts=6, iterations=150, learning_rate=0.05, trust_radius=1.5,
                          min_distance=0.3)


def noisy(log_q: np.ndarray, commands: np.ndarray, seed: int) -> np.ndarray:
    return synthetic(log_q, commands) + np.random.default_rng(seed).normal(0.0, 0.01, log_q.shape[:-1])


def random_data(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    log_q = rng.uniform(LO, HI, (n, 12))
    cmd = rng.uniform(-0.6, 0.6, (n, 2))
    targets = np.zeros((n, 13))
    targets[:, -1] = noisy(log_q, cmd, seed + 1)
    inputs = np.concatenate([np.exp(log_q), np.stack([desired_state(PARAMS, *c) for c in cmd])], axis=1)
    return inputs, targets


def reoptimise(ensemble, grid):
    return optimise(PARAMS, grid, ensemble, OPT, log=lambda line: None)[0]


def evaluate(round_index: int, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norms = np.zeros((*q.shape[:2], 13))
    norms[..., -1] = noisy(np.log(q), CMDS[:, None, :], 100 + round_index)
    return norms, np.zeros(q.shape[:2], dtype=bool)


def regret(schedule: pl.DataFrame) -> np.ndarray:
    return synthetic(np.log(schedule.select(Q_COLUMNS).to_numpy()), CMDS) - 1.0


def run_synthetic(tmp_path: Path, initial: int = 150):
    inputs, targets = random_data(initial, 0)
    ensemble = ridge(Ensemble([Poly() for _ in range(CFG.ensemble)], NORM), inputs, targets, -1)
    result = refine_loop(cfg=CFG, grid=GRID, desired=DESIRED, ensemble=ensemble,
                         schedule=reoptimise(ensemble, GRID), inputs=inputs, targets=targets, evaluate=evaluate,
                         retrain=ridge, reoptimise=reoptimise, q_range=(0.1, 100.0), work_dir=tmp_path / "work",
                         fingerprint="synthetic", total_before=initial, log=lambda line: None)
    return result


MLP_CFG = dataclasses.replace(CFG, rounds=6, ensemble=3)


def mlp_initial(inputs: np.ndarray, targets: np.ndarray) -> Ensemble:
    """The stage's surrogate, small: 2 x 32 ReLU networks of different seeds, each on a bootstrap resample."""
    members = []
    for i in range(MLP_CFG.ensemble):
        torch.manual_seed(i)
        members.append(build_network(24, 13, 2, 32))
    return fine_tune(Ensemble(members, Normalisation.fit(inputs, targets)), inputs, targets, epochs=150,
                     learning_rate=3e-3, batch_size=32, seed=0, round_index=-1, threads=1)


@pytest.mark.slow
def test_refinement_finds_the_moving_minima_and_beats_a_one_shot_fit(tmp_path):
    """The stage's trainer (bootstrap warm starts of MLPs) on the synthetic problem: 150 random evaluations,
    then 6 rounds x 4 per node at 9 nodes; against one fit of 150 + 216 random evaluations."""
    inputs, targets = random_data(150, 0)

    def retrain(ensemble, x, y, round_index):
        return fine_tune(ensemble, x, y, epochs=30, learning_rate=1e-3, batch_size=32, seed=0,
                         round_index=round_index, threads=1, new_rows=len(x) - len(inputs))

    start = mlp_initial(inputs, targets)
    initial = regret(reoptimise(start, GRID))
    result = refine_loop(cfg=MLP_CFG, grid=GRID, desired=DESIRED, ensemble=start, schedule=reoptimise(start, GRID),
                         inputs=inputs, targets=targets, evaluate=evaluate, retrain=retrain, reoptimise=reoptimise,
                         q_range=(0.1, 100.0), work_dir=tmp_path, fingerprint="mlp", total_before=150,
                         log=lambda line: None)
    refined = regret(result.schedule)
    all_inputs, all_targets = random_data(150 + result.rollouts, 0)
    one_shot = regret(reoptimise(mlp_initial(all_inputs, all_targets), GRID))
    assert result.rollouts == 6 * 9 * 4
    # Deterministic for one float path, not across them (torch's kernels differ by instruction set).
    # Measured, refined against one-shot (mean regret; worst node):
    #   pinned (ATEN avx2, MKL AVX2; AMD Zen 5 and an AMD AVX2 machine): 0.38 vs 0.53; 1.25 vs 1.42
    #   ATEN_CPU_CAPABILITY=default: 0.43; 0.93    avx512 (AMD Zen 5): 0.44; 0.94
    #   the Intel machine these bounds were first set on (unpinned): 0.29; 0.63
    # so the bounds leave room around all of them: every node within ln Q ~1.5 of the truth, the mean
    # at least 10 % below the one-shot fit's, the worst node below the one-shot fit's worst.
    assert (refined < 1.5).all(), (refined, one_shot, initial)
    assert refined.mean() < 0.9 * one_shot.mean() and refined.max() < one_shot.max(), (refined, one_shot)
    assert refined.mean() < 0.25 * initial.mean(), (refined, initial)


def test_resume_after_a_lost_round_gives_the_same_tables(tmp_path):
    first = run_synthetic(tmp_path)
    (tmp_path / "work/round-002/schedule.parquet").unlink()
    (tmp_path / "work/round-001/evaluations.parquet").unlink()
    again = run_synthetic(tmp_path)
    assert again.schedule.equals(first.schedule) and again.evaluations.equals(first.evaluations)


def test_diverse_selection_keeps_points_apart_and_best_first():
    points = np.array([[0.0] * 12, [0.01] * 12, [1.0] * 12, [2.0] * 12])
    values = np.array([0.0, 0.1, 0.2, 0.3])
    assert diverse_select(points, values, 2, 0.5).tolist() == [0, 2]
    assert diverse_select(points, values, 4, 0.5).tolist() == [0, 2, 3, 1]
    assert diverse_select(points, values, 3, 0.0).tolist() == [0, 1, 2]


# ----------------------------------------------------------------------------- the stage on rollouts


def _stage(tmp: Path, *args: str, **kw) -> subprocess.Popen | subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, str(REPO / "stages/refine.py"), *args]
    if kw.get("background"):
        return subprocess.Popen(cmd, cwd=tmp, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize(("field", "value"), [("rounds", 0), ("per_node", 0), ("kappa", -1.0), ("per_node", 40)])
def test_bad_refine_params_name_the_field_and_exit_2(tmp_path, field, value):
    raw = tiny_raw()
    raw["refine"][field] = value
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    (tmp_path / "refined_q.parquet").write_text("keep")
    done = _stage(tmp_path, "params.yaml", "d", "g", "m", "o", "out", "refined_q.parquet", "r.json", "c.csv")
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and f"refine.{field}" in lines[0], done.stderr
    assert (tmp_path / "refined_q.parquet").read_text() == "keep"


@pytest.fixture(scope="module")
def tiny_inputs(tmp_path_factory) -> Path:
    """A tiny collection's dataset, model, grid and schedule (the stages' functions)."""
    from quad.study.collect import collect
    from quad.study.dataset import build_dataset
    from quad.study.grid import best_per_node
    from quad.study.train import train

    tmp = tmp_path_factory.mktemp("refine_inputs")
    raw = tiny_raw(rollouts=24, shard_size=12)
    raw["refine"].update(rounds=2, per_node=2, random_starts=1, iterations=5, epochs=1, ensemble=2, shard_size=5)
    (tmp / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    params = params_from_dict(raw)
    collect(params, tmp / "rollouts")
    dataset = build_dataset(params, tmp / "rollouts", workers=1)
    dataset.write_parquet(tmp / "dataset.parquet")
    model, _, _ = train(dataset, params.train, log=lambda line: None)
    from quad.surrogate.ensemble import Ensemble as TrainedEnsemble

    TrainedEnsemble.of_surrogates([model], [params.train.seed]).save(tmp / "ensemble")
    grid = best_per_node(dataset, params.grid)
    grid.write_parquet(tmp / "grid.parquet")
    optimise(params, grid, model, params.optimise, log=lambda line: None)[0].write_parquet(tmp / "optimised.parquet")
    return tmp


def _run(inputs: Path, where: Path, workers: int, background: bool = False):
    raw = yaml.safe_load((inputs / "params.yaml").read_text())
    raw["refine"]["workers"] = workers
    where.mkdir(parents=True, exist_ok=True)
    (where / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    return _stage(where, "params.yaml", str(inputs / "dataset.parquet"), str(inputs / "grid.parquet"),
                  str(inputs / "ensemble"), str(inputs / "optimised.parquet"), "out", "refined_q.parquet",
                  "refine.json", "curves.csv", background=background)


def _tables(where: Path) -> list[bytes]:
    return [(where / name).read_bytes() for name in ("refined_q.parquet", "out/evaluations.parquet",
                                                     "out/curves.parquet")]


def test_same_refined_schedule_with_1_and_2_workers_and_after_sigkill(tiny_inputs, tmp_path):
    one = _run(tiny_inputs, tmp_path / "one", 1)
    assert one.returncode == 0, one.stderr
    two = _run(tiny_inputs, tmp_path / "two", 2)
    assert two.returncode == 0, two.stderr
    assert _tables(tmp_path / "one") == _tables(tmp_path / "two")
    refined = pl.read_parquet(tmp_path / "one/refined_q.parquet")
    assert refined.height == 9 and set(Q_COLUMNS) <= set(refined.columns)
    assert pl.read_parquet(tmp_path / "one/out/evaluations.parquet").height == 2 * 9 * 2

    proc = _run(tiny_inputs, tmp_path / "killed", 1, background=True)
    marker = tmp_path / "killed/out/rounds/round-000/evaluations.parquet"
    deadline = time.monotonic() + 300
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    again = _run(tiny_inputs, tmp_path / "killed", 1)
    assert again.returncode == 0, again.stderr
    assert _tables(tmp_path / "killed") == _tables(tmp_path / "one")
