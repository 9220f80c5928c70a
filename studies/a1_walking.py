"""The walking table of the packaged A1 (docs/robots.md, "The A1, measured").

    .venv/bin/python studies/a1_walking.py [Q_SET ...] > a1_controller.md

The controller_report stage's table (quad.study.controller_report.report) on params.yaml with
robot.model a1 and every SRBD figure and the standing height derived from its MJCF (null), for
the given Q sets (default: reference) under WBIC, 10 s per command of the 5 x 5 grid.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import yaml

from quad.study.controller_report import report


def a1_params(q_sets: list[str]) -> dict:
    raw = yaml.safe_load(Path("params.yaml").read_text())
    raw["robot"].update(model="a1", mass_kg=None, com_B_m=None, inertia_B_kgm2=None)
    raw["mpc"]["desired_height_m"] = None
    raw["controller_report"].update(q_sets=q_sets, stance_kinds=["wbic"])
    return raw


def main() -> None:
    q_sets = sys.argv[1:] or ["reference"]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "a1.yaml"
        path.write_text(yaml.safe_dump(a1_params(q_sets), sort_keys=False))
        md, _ = report(str(path))
    print(md)


if __name__ == "__main__":
    main()
