"""The SRBD figures of the packaged robots derived from their MJCF, beside the ones params.yaml gives.

    .venv/bin/python studies/robot_figures.py [PARAMS] [ROBOT ...]

Prints one markdown table per robot (quad.robot.srbd.figures_table): for the params file's own
robot its figures against params.yaml's (the Go2: Table I of the paper); for any other robot its
figures as the study would use them (derived, as `quad sim --robot` and the A1 experiment do).
docs/robots.md shows the output.
"""

from __future__ import annotations

import argparse

import yaml

from quad.cli_checks import on_robot
from quad.config import load_params
from quad.robot.srbd import figures_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("params", nargs="?", default="params.yaml")
    parser.add_argument("robots", nargs="*", default=["go2", "a1"])
    args = parser.parse_args()
    params = load_params(args.params)
    with open(args.params) as f:
        raw = yaml.safe_load(f)["robot"]
    for name in args.robots:
        if name == params.robot.model:
            p, given = params, raw
        else:
            p, given = on_robot(params, name), {}
        print(f"### {name}\n\n{figures_table(p, given)}\n")


if __name__ == "__main__":
    main()
