"""DVC stage `check_params`: validate the whole params.yaml before any other stage runs.

    python stages/check_params.py PARAMS STAMP

Every other stage depends on STAMP, so DVC runs this stage first whenever params.yaml changes.
A params file that a stage would refuse (quad.config.load_params: types, bounds, cross-field
checks, the MPC's QP conditioning; quad.config.tree.check_study: the commands against the gait;
robot.files_dir holds every file of the robot, so that DVC sees an edit to any of them)
stops `dvc repro` and `dvc exp run` here, before DVC removes any other stage's outputs. STAMP's
content never depends on the values, so a valid change of params reruns only the stages that
depend on the changed keys.
"""

import sys

from quad.config import load_params
from quad.config.tree import check_study
from quad.robot.files import check_files_dir
from quad.robot.mjcf import PACKAGED, load_robot
from quad.stage import run_stage
from quad.store.io import write_text_atomic

STAMP_TEXT = "params.yaml: valid (stages/check_params.py)\n"


def main(params_path: str, stamp: str) -> None:
    params = load_params(params_path)
    check_study(params)
    robot = load_robot(params.robot.model, params.robot.names)
    check_files_dir(robot.files, params.robot.files_dir, packaged=params.robot.model in PACKAGED)
    write_text_atomic(stamp, STAMP_TEXT)


if __name__ == "__main__":
    sys.exit(run_stage("check_params", main, __doc__))
