"""The real `dvc repro` of the whole pipeline on a tiny configuration, in a temporary copy of the repo."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import polars as pl
import pytest
import yaml
from tiny_config import REPO, copy_tiny_repo, run_dvc

from quad.columns import INPUT_COLUMNS, NORM_COLUMNS
from quad.config.tree import TUNERS
from quad.sim.disturbance_draw import DRAW_COLUMNS
from quad.store.rollout_jobs import INDEX_SCHEMA
from quad.surrogate.ensemble import Ensemble
from quad.surrogate.network import Surrogate
from quad.surrogate.robust_model import RobustSurrogate

STAGES = ["check_params", "controller_report", "collect", "dataset", "train", "grid", "optimise", "baselines", "refine",
          "validate", "profiles", "robustness", "robust_collect", "robust_dataset", "robust_train", "robust_tune",
          "robust_refine", "robust_baselines", "robust_offset", "robust_validate", "adaptive_tune", "adaptive_validate",
          "sensed_validate"]


_dvc = run_dvc


def _ran(output: str) -> list[str]:
    return [s for s in STAGES if f"Running stage '{s}'" in output]


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    """A copy of the tracked files (no data, no lock), tiny params, its own git repo."""
    return copy_tiny_repo(tmp_path_factory.mktemp("repo"))


@pytest.mark.slow
def test_dvc_repro_end_to_end(repo: Path):
    first = _dvc(repo, "repro")
    assert _ran(first.stdout) == STAGES

    index = pl.read_parquet(repo / "data/rollouts/index.parquet")
    assert dict(index.schema) == INDEX_SCHEMA and index.height == 12
    assert sorted(index["rollout_id"].to_list()) == list(range(12))
    dataset = pl.read_parquet(repo / "data/dataset.parquet")
    assert set(INPUT_COLUMNS) | set(NORM_COLUMNS) | {"rollout_id", "split", "fell"} <= set(dataset.columns)
    assert set(dataset["split"].unique().to_list()) <= {"train", "val", "test"}
    model = Surrogate.load(repo / "data/model.npz")
    assert model.hidden_layers == 2 and model.hidden_units == 16
    ensemble = Ensemble.load(repo / "data/ensemble")
    assert len(ensemble.members) == 2 and ensemble.seeds == [0, 1]
    train = json.loads((repo / "reports/train.json").read_text())
    assert {"val_mse", "test_mse"} <= set(train) and len(train["test_r2"]) == 13
    assert pl.read_csv(repo / "reports/train_loss.csv").columns[:3] == ["epoch", "train_loss", "val_loss"]
    grid = pl.read_parquet(repo / "data/grid.parquet")
    assert grid.height == 9 and {"node_vx", "node_vy", "n_rollouts", "best_e_composite"} <= set(grid.columns)
    optimised = pl.read_parquet(repo / "data/optimised_q.parquet")
    q = optimised.select([c for c in optimised.columns if c.startswith("q_")]).to_numpy()
    assert optimised.height == 9 and q.shape[1] == 12 and (q >= 0.1 - 1e-9).all() and (q <= 100 + 1e-9).all()
    tuned = pl.read_parquet(repo / "data/baselines/tuned_q.parquet")
    assert {"random", "cmaes", "bo"} <= set(tuned["tuner"]) and set(tuned["tuner"]) <= set(TUNERS)
    assert tuned.filter(pl.col("tuner") != "dataset_best")["rollouts_used"].to_list() == [4] * 5
    assert len(list((repo / "data/baselines/evaluations").glob("round-*/index.parquet"))) >= 2
    assert list((repo / "data/baselines/evaluations").glob("round-00000/shard-*.mcap"))
    assert pl.read_csv(repo / "reports/baselines_curves.csv").columns == ["tuner", "rollouts", "best_so_far_mean",
                                                                          "nodes"]
    nodes = pl.read_parquet(repo / "data/validation/nodes.parquet")
    refined = pl.read_parquet(repo / "data/refined_q.parquet")
    assert refined.height == 9 and refined.columns == optimised.columns
    refine = json.loads((repo / "reports/refine.json").read_text())
    assert refine["rollouts_refinement"] == 2 * 2 * 9 and refine["rollouts_total"] == 12 + 36
    assert pl.read_parquet(repo / "data/refined/evaluations.parquet").height == 36
    assert set(nodes["method"].unique().to_list()) == {"optimised", "refined", "manual", "reference", "paper_fcnn",
                                                        *tuned["tuner"].to_list()}
    seeds = 2
    assert nodes.filter(~pl.col("paper_node")).height == (9 * 4 + tuned.height) * seeds
    metrics = json.loads((repo / "reports/validation.json").read_text())
    assert {"vx+0.70_vy+0.00", "vx+0.00_vy+0.20"} == set(metrics["paper_nodes"])
    assert "reduction_vs_manual_pct_mean" in metrics["grid"]
    assert "vs_best_tuner" in metrics["methods"]["optimised"]["grid"]
    assert metrics["methods"]["random"]["rollouts"] == 8 and metrics["methods"]["optimised"]["rollouts"] == 12
    assert metrics["methods"]["refined"]["rollouts"] == 12 + 36
    assert "vs_best_tuner" in metrics["methods"]["refined"]["grid"]
    report = (repo / "reports/validation.md").read_text()
    assert "Table III" in report and "Table V" in report and "5.71" in report and "## Verdict" in report
    assert len(list((repo / "reports/figures/validation").glob("*.png"))) == 2 * 4 + 2 + 1
    assert len(list((repo / "data/validation").glob("*.rrd"))) == 2 * 4          # manual, reference, optimised, refined
    assert (repo / "reports/figures/fig1_best_composite.png").stat().st_size > 0
    robust_index = pl.read_parquet(repo / "data/robust_rollouts/index.parquet")
    assert set(DRAW_COLUMNS) <= set(robust_index.columns) and robust_index.height == 8
    robust_data = pl.read_parquet(repo / "data/robust_dataset.parquet")
    assert set(DRAW_COLUMNS) | {"fell", "e_composite"} <= set(robust_data.columns)
    assert RobustSurrogate.load(repo / "data/robust_model.npz").hidden_units == 16
    robust_q = pl.read_parquet(repo / "data/robust_q.parquet")
    assert robust_q.height == 9 and {"pred_p_fall", "constraint_ok", "guards_ok"} <= set(robust_q.columns)
    robust_runs = pl.read_parquet(repo / "data/robust_validate/runs.parquet")
    robust_tuned = pl.read_parquet(repo / "data/robust_baselines/tuned_q.parquet")
    assert set(robust_tuned["tuner"]) == {"random", "cmaes", "bo"} and (robust_tuned["rollouts_used"] == 4).all()
    fixed = robust_runs.filter(pl.col("condition") != "tuned nodes")
    assert {"robust", "robust_refined", "robust_offset", "optimised", "refined", "manual", "reference"} == set(
        fixed["method"])
    assert fixed.height == 6 * 7 * 2                 # 6 conditions (tiny), 7 methods, 2 seeds, 1 command
    at_nodes = robust_runs.filter(pl.col("condition") == "tuned nodes")
    assert at_nodes.height == (4 * 2 + robust_tuned.height) * 2     # the 3 robust schedules, manual, tuners; 2 seeds
    offset = json.loads((repo / "reports/robust_offset.json").read_text())
    assert len(offset["q_factor"]) == 12 and offset["rollouts"] == 6 * 1 * 1 * (1 + 4 * 2)
    robust_offset_q = pl.read_parquet(repo / "data/robust_offset_q.parquet")
    assert robust_offset_q.select(robust_q.columns[:4]).equals(robust_q.select(robust_q.columns[:4]))
    assert not (repo / "data/.robust_offset-work").exists()
    refined_robust = json.loads((repo / "reports/robust_refine.json").read_text())
    assert refined_robust["rollouts_refinement"] == 9 * 2 and pl.read_parquet(repo / "data/robust_refined_q.parquet")\
        .height == 9
    assert "## Falls" in (repo / "reports/robust_validate.md").read_text()
    assert "## Against the robust tuners" in (repo / "reports/robust_validate.md").read_text()
    adaptive_q = pl.read_parquet(repo / "data/adaptive_q.parquet")
    assert adaptive_q.height == 9 * 2 and sorted(adaptive_q["load_kg"].unique().to_list()) == [0.0, 5.0]
    assert pl.read_parquet(repo / "data/adaptive_validate/step.parquet").height == 2      # 2 levels x 1 seed
    adaptive_runs = pl.read_parquet(repo / "data/adaptive_validate/runs.parquet")
    assert adaptive_runs.filter(pl.col("part") == "load").height == 2 * 2 * 10           # levels, seeds, methods
    assert adaptive_runs.filter(pl.col("part") != "load").height == 2 * 5                # step and removal, 5 methods
    assert "## Four ways" in (repo / "reports/adaptive_validate.md").read_text()
    sensed = pl.read_parquet(repo / "data/sensed_validate/runs.parquet")
    assert set(sensed["estimation"]) == {"truth", "estimator"}
    assert set(sensed["method"]) == {"robust_offset", "adaptive", "manual", "reference"}
    assert "## Verdict" in (repo / "reports/sensed_validate.md").read_text()
    assert pl.read_csv(repo / "reports/sensed_latency.csv").height == 2 * 4                 # 2 latencies, 4 methods

    second = _dvc(repo, "repro")
    assert _ran(second.stdout) == [], second.stdout

    raw = yaml.safe_load((repo / "params.yaml").read_text())
    raw["robust"]["train"]["fall_weight"] = 0.05       # the robust surrogate only: what reads it reruns, no more
    (repo / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    third = _dvc(repo, "repro")
    assert _ran(third.stdout) == ["check_params", "robust_train", "robust_tune", "robust_refine", "robust_baselines",
                                  "robust_offset", "robust_validate", "adaptive_tune",
                                  "adaptive_validate", "sensed_validate"], third.stdout


BENCHES = {
    "bench_collect.py": ["--rollouts", "4", "--shard-size", "2"],
    "bench_controller.py": ["--repeats", "1"],
    "bench_estimator.py": ["--repeats", "1", "--duration", "0.3"],
    "bench_logging.py": ["--n", "1"],
    "bench_physics.py": ["--repeats", "1"],
    "bench_profile.py": ["--duration", "10", "--repeats", "1"],   # the built-in profiles span 10 s
    "bench_qp.py": ["--rollouts", "1", "--capture", "qp_capture.npz"],
    "bench_refine.py": ["--nodes", "2", "--train-rows", "64"],
    "bench_robustness.py": ["--sample", "2"],
    "bench_stages.py": ["--times", "data/.stage-times.jsonl"],   # the tiny repro's own record (tiny_config.run_dvc)
    "bench_study.py": ["--rollouts", "1", "--bo-trials", "4"],
    "bench_train.py": ["--max-epochs", "1"],
    "bench_wbic.py": ["--repeats", "1"],
}
"""Every maintained benchmark of bench/ at a tiny size (the tiny pipeline's params and outputs)."""


def test_every_maintained_benchmark_is_here_and_tested():
    repo_bench = Path(__file__).resolve().parents[1] / "bench"
    assert sorted(p.name for p in repo_bench.glob("*.py")) == sorted(BENCHES)


@pytest.mark.slow
def test_every_benchmark_runs_at_a_tiny_size(repo: Path):
    """Each benchmark runs to the end on the tiny pipeline's params and outputs and prints its figures
    (some number), without a traceback; two at a time (the machine's cores), every failure reported."""
    if not (repo / "data" / "optimised_q.parquet").exists():
        _dvc(repo, "repro")
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "RAY_USAGE_STATS_ENABLED": "0", "PYTHONPATH": str(REPO)}

    def run(name: str) -> str | None:
        done = subprocess.run([sys.executable, f"bench/{name}", *BENCHES[name]], cwd=repo, env=env,
                              capture_output=True, text=True, timeout=600)
        if done.returncode != 0 or "Traceback" in done.stderr or not any(ch.isdigit() for ch in done.stdout):
            return f"{name} (exit {done.returncode}):\n{done.stdout[-1500:]}\n{done.stderr[-2500:]}"
        return None

    with ThreadPoolExecutor(2) as pool:
        failures = [f for f in pool.map(run, sorted(BENCHES)) if f]
    assert not failures, "\n\n".join(failures)
