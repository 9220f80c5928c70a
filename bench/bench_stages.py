"""Each stage's wall time in one run of the pipeline, on a reduced study whose counts scale to the paper's.

    .venv/bin/python bench/bench_stages.py [--fraction 0.1] [--keep DIR]
    .venv/bin/python bench/bench_stages.py --times data/.stage-times.jsonl     # a run's own record

The first form copies the repository's tracked files into a temporary folder, scales params.yaml by
--fraction F (below), runs `dvc repro` there (each stage records its wall time: QUAD_STAGE_TIMES,
quad/stage.py) and prints every stage's time, the count that stage's work is proportional to, and
the paper-scale projection (time / the count's ratio; "fixed" where the work does not scale, such as
the 195-node grid and optimise's Adam steps). The second prints the same table from a record
(`make repro` writes data/.stage-times.jsonl), without a projection. Scaled by F, rounded and kept
at a working minimum: collect.rollouts (collect, dataset and train grow with it), baselines.budget,
refine.per_node (its retrainings grow with the collection too), the seeds of validate, profiles
and robustness, controller_report.duration_s, and the CMA-ES generations of robust_offset and
adaptive_tune (their baseline rollouts, a generation's worth, add to the upper bound). The
projection is a line through zero: start-up costs (numba compilation, the workers' spawn, ~10-20 s a
stage) make it an upper bound at small F.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
# stage -> the dotted params key of the count its work is proportional to (absent: fixed size).
SCALED = {
    "controller_report": "controller_report.duration_s",
    "collect": "collect.rollouts",
    "dataset": "collect.rollouts",
    "train": "collect.rollouts",
    "baselines": "baselines.budget",
    "refine": "refine.per_node",
    "validate": "validate.seeds",
    "profiles": "profiles.seeds",
    "robustness": "robustness.seeds",
    "robust_collect": "robust.collect.rollouts",
    "robust_dataset": "robust.collect.rollouts",
    "robust_train": "robust.collect.rollouts",
    "robust_validate": "robust.validate.seeds",
    "robust_offset": "robust.offset.generations",
    "adaptive_tune": "adaptive.tune.generations",
}
# The least each count is scaled to (budget: above BO's 20 startup trials).
MINIMUM = {"duration_s": 1.0, "rollouts": 500, "budget": 24, "per_node": 2, "seeds": 2, "generations": 2}
LATER = ("robust_", "adaptive_")
"""Stages of the later issues (the robust study and the load adaptation): counted apart from the
nominal study's."""


def _get(raw: dict, key: str):
    for part in key.split("."):
        raw = raw[part]
    return raw


def scaled_params(raw: dict, fraction: float) -> dict:
    """params.yaml's mapping with every count of SCALED times ``fraction`` (rounded, at least MINIMUM)."""
    out = json.loads(json.dumps(raw))
    for key in set(SCALED.values()):
        *parents, leaf = key.split(".")
        section = _get(out, ".".join(parents))
        value = section[leaf] * fraction
        value = max(MINIMUM[leaf], round(value, 1) if isinstance(section[leaf], float) else round(value))
        section[leaf] = min(value, section[leaf])
    return out


def read_times(path: Path) -> dict[str, float]:
    """stage -> wall s, from a QUAD_STAGE_TIMES record (the last line of each stage)."""
    times = {}
    for line in path.read_text().splitlines():
        if line.strip():
            entry = json.loads(line)
            times[entry["stage"]] = float(entry["wall_s"])
    return times


def table(times: dict[str, float], full: dict | None = None, reduced: dict | None = None) -> str:
    """Markdown: stage, wall time, and (with both params mappings) the scaled count and the projection;
    totals for the nominal study, the later stages (robust_*, adaptive_*) and all."""
    rows = ["| stage | wall time | scaled count | paper scale (projected) |", "|---|---:|---|---:|"]
    total = {"nominal": 0.0, "later": 0.0}
    projected = {"nominal": 0.0, "later": 0.0}
    for stage, wall in times.items():
        part = "later" if stage.startswith(LATER) else "nominal"
        total[part] += wall
        count, proj = "", ""
        if full is not None and reduced is not None:
            if stage in SCALED:
                key = SCALED[stage]
                ratio = _get(reduced, key) / _get(full, key)
                count = f"{key} {_get(reduced, key):g} of {_get(full, key):g}"
                projected[part] += wall / ratio
                proj = f"{wall / ratio / 60:.1f} min"
            else:
                count, proj = "fixed", f"{wall / 60:.1f} min"
                projected[part] += wall
        rows.append(f"| {stage} | {wall:.1f} s | {count} | {proj} |")
    for name, parts in (("nominal study", ("nominal",)), ("robust and adaptive (robust_*, adaptive_*)", ("later",)),
                        ("all", ("nominal", "later"))):
        wall = sum(total[p] for p in parts) / 60
        proj = f"{sum(projected[p] for p in parts) / 60:.1f} min" if full is not None else ""
        rows.append(f"| {name} | {wall:.1f} min | | {proj} |")
    return "\n".join(rows)


def run_reduced(fraction: float, keep: Path | None) -> None:
    full = yaml.safe_load((REPO / "params.yaml").read_text())
    reduced = scaled_params(full, fraction)
    work = Path(tempfile.mkdtemp(prefix="quad-bench-stages-")) if keep is None else keep
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    for name in files:
        if name == "dvc.lock" or name.startswith("reports/") or not (REPO / name).is_file():
            continue
        (work / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, work / name)
    (work / "params.yaml").write_text(yaml.safe_dump(reduced, sort_keys=False))
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"],
                ["git", "-c", "user.email=b@b", "-c", "user.name=b", "commit", "-qm", "bench"]):
        subprocess.run(cmd, cwd=work, check=True, capture_output=True)
    record = work / "data" / ".stage-times.jsonl"
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "RAY_USAGE_STATS_ENABLED": "0", "PYTHONPATH": str(work),
           "QUAD_STAGE_TIMES": str(record), "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    print(f"reduced study (fraction {fraction:g}) in {work}", flush=True)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "dvc", "repro"], cwd=work, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        sys.exit(f"bench_stages: dvc repro failed in {work}:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
    print(table(read_times(record), full, reduced))
    print(f"\n`dvc repro` in all: {wall / 60:.1f} min (the stages' own times plus DVC's hashing and checks)")
    if keep is None:
        shutil.rmtree(work, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fraction", type=float, default=0.1)
    ap.add_argument("--keep", type=Path, help="run in this (new) folder and keep it")
    ap.add_argument("--times", type=Path, help="print the table of this QUAD_STAGE_TIMES record instead")
    args = ap.parse_args()
    if args.times is not None:
        print(table(read_times(args.times)))
    elif not 0 < args.fraction <= 1:
        sys.exit(f"bench_stages: --fraction {args.fraction:g} is outside (0, 1]")
    else:
        run_reduced(args.fraction, args.keep)


if __name__ == "__main__":
    main()
