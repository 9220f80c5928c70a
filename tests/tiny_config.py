"""A tiny configuration of the whole pipeline (tests only): seconds instead of hours."""

from __future__ import annotations

import copy
import os
import shutil
import subprocess
import sys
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
    raw["profiles"].update(names=["ramp"], seeds=2, workers=1,          # the built-ins span 10 s
                           payload_kg=0.0)      # the load changes: tests/test_robustness.py
    raw["robustness"].update(commands_vx_mps=[0.6], commands_vy_mps=[0.0], payload_kg=[2.5],
                             friction_coefficient=[0.45], push_impulse_Ns=[10.0], duration_s=1.2, seeds=2, workers=1)
    raw["robust"]["collect"].update(rollouts=8, duration_s=0.3)
    raw["robust"]["disturbances"]["push"].update(time_s=[0.05, 0.2])        # within the 0.3 s rollouts
    raw["robust"]["tune"].update(samples=4, iterations=5)
    raw["robust"]["refine"].update(rounds=1, per_node=2, epochs=1, workers=1)
    raw["robust"]["baselines"].update(budget=4, workers=1)
    raw["robust"]["validate"].update(commands_vx_mps=[0.6], commands_vy_mps=[0.0], payload_kg=[5.0],
                                     friction_coefficient=[0.45], push_impulse_Ns=[10.0], push_time_s=0.1,
                                     duration_s=0.5, seeds=2, node_seeds=2, workers=1)
    raw["robust"]["offset"].update(commands_vx_mps=[0.3], commands_vy_mps=[0.0], generations=2, population=4, seeds=1,
                                   workers=1)
    raw["adaptive"]["tune"].update(loads_kg=[0.0, 5.0], commands_vx_mps=[0.3], commands_vy_mps=[0.0], generations=2,
                                   population=4, seeds=1, workers=1)
    raw["adaptive"]["validate"].update(commands_vx_mps=[0.6], commands_vy_mps=[0.0], payload_kg=[0.0, 5.0],
                                       duration_s=0.5, seeds=2, step_at_s=0.3, step_duration_s=0.8, step_seeds=1,
                                       profile_at_s=5.0, profile_duration_s=10.0, profile_seeds=1, workers=1)
    raw["sensed"]["validate"].update(seeds=2, node_seeds=1, latency_ms=[0.0, 5.0], latency_seeds=1, workers=1)
    return raw


def write_tiny(path: Path, **collect) -> Path:
    path.write_text(yaml.safe_dump(tiny_raw(**collect), sort_keys=False))
    return path


def copy_tiny_repo(dst: Path, *, stages: tuple[str, ...] | None = None) -> Path:
    """A copy of the tracked files in ``dst`` (no data, no lock, no reports), tiny params, its own git
    repo; ``stages``: keep only those stages of dvc.yaml."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO, capture_output=True,
                           text=True, check=True).stdout.split()
    for name in files:
        if name == "dvc.lock" or name.startswith("reports/") or not (REPO / name).is_file():
            continue
        (dst / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, dst / name)
    write_tiny(dst / "params.yaml")
    if stages is not None:
        pipeline = yaml.safe_load((REPO / "dvc.yaml").read_text())
        names = stages if "check_params" in stages else ("check_params", *stages)   # every stage's first dep
        pipeline = {"stages": {name: pipeline["stages"][name] for name in names}}
        (dst / "dvc.yaml").write_text(yaml.safe_dump(pipeline, sort_keys=False))
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"],
                ["git", "-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "tiny"]):
        subprocess.run(cmd, cwd=dst, check=True, capture_output=True)
    return dst


def run_dvc(repo: Path, *args: str) -> subprocess.CompletedProcess:
    """dvc in a copy made by copy_tiny_repo, its stages importing this checkout's quad (the same code as the
    copy's: sharing the checkout's compiled-kernel cache spares each copy the kernels' compile, about a minute)."""
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "RAY_USAGE_STATS_ENABLED": "0", "PYTHONPATH": str(REPO),
           "QUAD_STAGE_TIMES": str(repo / "data" / ".stage-times.jsonl"),
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    done = subprocess.run([sys.executable, "-m", "dvc", *args], cwd=repo, env=env, capture_output=True, text=True,
                          timeout=900)
    assert done.returncode == 0, f"dvc {' '.join(args)} failed:\n{done.stdout}\n{done.stderr}"
    return done
