"""A tiny configuration of the whole pipeline (tests only): seconds instead of hours."""

from __future__ import annotations

import copy
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]


def tiny_raw(**collect) -> dict:
    """params.yaml with every stage shrunk; collect fields overridable."""
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    raw = copy.deepcopy(raw)
    raw["controller_report"].update(q_sets=["reference"], stance_kinds=["wbic"], duration_s=0.5, vx_mps=[0.0],
                                    vy_mps=[0.0], workers=1)
    raw["collect"].update({"rollouts": 12, "shard_size": 4, "duration_s": 0.3, "workers": 1, **collect})
    raw["train"].update(max_epochs=3, hidden_units=16, hidden_layers=2, patience=2, batch_size=4, threads=1, ensemble=2)
    raw["grid"].update(step_mps=0.6, vx_range_mps=[-0.6, 0.6], vy_range_mps=[-0.6, 0.6])
    raw["optimise"].update(iterations=20)
    raw["validate"].update(duration_s=0.3, workers=1, seeds=2)
    raw["baselines"].update(budget=4, nodes_vx_mps=[0.0, 0.6], nodes_vy_mps=[0.0], bo_nodes=1, bo_startup_trials=2,
                            batch=2, cmaes_population=4, workers=1)
    raw["refine"].update(rounds=2, per_node=2, random_starts=1, iterations=5, epochs=1, ensemble=2, workers=1,
                         shard_size=8, replay_rows=0)
    return raw


def write_tiny(path: Path, **collect) -> Path:
    path.write_text(yaml.safe_dump(tiny_raw(**collect), sort_keys=False))
    return path
