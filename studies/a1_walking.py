"""The walking tables of the packaged A1 (docs/robots.md, "The A1, measured").

    .venv/bin/python studies/a1_walking.py [Q_SET ...] [--stances wbic,jtf]
        [--gait-q-sets reference_a1_pace,reference_a1_bound] [--json METRICS.json] > a1_controller.md

The controller_report stage's tables (quad.study.controller_report.report) on params.yaml with
robot.model a1 and every SRBD figure and the standing height derived from its MJCF (null), for
the given Q sets (default: reference) under each of --stances (default wbic), 10 s per command of
the 5 x 5 grid; then each gait of controller_report.gaits (pace, bound) under WBIC with its A1 Q
set (--gait-q-sets, in the order of the gaits), on the commands that gait follows on the A1
(quad.config.tree.gait_refusal); --json writes the report's metrics too. reports/a1/controller.md and
controller.json are its output for ``reference_a1 manual reference_jtf --stances wbic,jtf``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import yaml

from quad.study.controller_report import report


def a1_params(q_sets: list[str], stances: list[str], gait_q_sets: list[str]) -> dict:
    raw = yaml.safe_load(Path("params.yaml").read_text())
    raw["robot"].update(model="a1", mass_kg=None, com_B_m=None, inertia_B_kgm2=None)
    raw["mpc"]["desired_height_m"] = None
    raw["controller_report"].update(q_sets=q_sets, stance_kinds=stances, gait_q_sets=gait_q_sets)
    return raw


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("q_sets", nargs="*", default=["reference"])
    ap.add_argument("--stances", default="wbic", help="comma-separated control.stance kinds")
    ap.add_argument("--gait-q-sets", default="reference_a1_pace,reference_a1_bound",
                    help="comma-separated, one per gait of controller_report.gaits")
    ap.add_argument("--json", help="write the report's metrics here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "a1.yaml"
        path.write_text(yaml.safe_dump(a1_params(args.q_sets, args.stances.split(","), args.gait_q_sets.split(",")),
                                       sort_keys=False))
        md, metrics = report(str(path))
    print(md)
    if args.json:
        Path(args.json).write_text(json.dumps(metrics, indent=2) + "\n")


if __name__ == "__main__":
    main()
