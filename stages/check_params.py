"""DVC stage `check_params`: validate the whole params.yaml before any other stage runs.

    python stages/check_params.py PARAMS STAMP

Every other stage depends on STAMP, so DVC runs this stage first whenever params.yaml changes.
A params file that a stage would refuse (quad.config.load_params: types, bounds, cross-field
checks, the MPC's QP conditioning; quad.config.commands.check_study: every stage's commands against the
gait; quad.sim.profile_fields.check_profiles: every command profile a stage walks, by name, length and
command; robot.files_dir holds every file of the robot, so that DVC sees an edit to any of them)
stops `dvc repro` and `dvc exp run` here, before DVC removes any other stage's outputs. STAMP's
content never depends on the values, so a valid change of params reruns only the stages that
depend on the changed keys.
"""

import sys

from quad.config import Params, load_params
from quad.config.commands import check_study
from quad.robot.files import check_files_dir
from quad.robot.mjcf import PACKAGED, load_robot
from quad.sim.profile_fields import check_profiles
from quad.stage import run_stage
from quad.store.io import write_text_atomic

STAMP_TEXT = "params.yaml: valid (stages/check_params.py)\n"


def check(params: Params) -> None:
    """The checks of loaded params that no single stage makes at load (ConfigError, one line naming
    the field): the commands and command profiles of every stage, the robot's files in files_dir."""
    check_study(params)
    check_profiles(params)
    robot = load_robot(params.robot.model, params.robot.names)
    check_files_dir(robot.files, params.robot.files_dir, packaged=params.robot.model in PACKAGED)


def main(params_path: str, stamp: str) -> None:
    check(load_params(params_path))
    write_text_atomic(stamp, STAMP_TEXT)


if __name__ == "__main__":
    sys.exit(run_stage("check_params", main, __doc__))
