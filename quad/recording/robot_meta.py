"""Which robot a log holds: the ``robot`` and ``robot_names`` keys of a rollout's MCAP metadata.

``quad sim`` records them for every run. A collection's shards (collect, robust_collect, the
tuners' and the refinement's evaluations) record them only for a robot other than the packaged
Go2 under the default names, so the study's Go2 shards keep their bytes; a log without the keys
is of that Go2. ``quad view`` and the Rerun recordings draw the robot :func:`logged_robot` names.
"""

from __future__ import annotations

import dataclasses

from quad.config import ConfigError
from quad.config.controller import RobotConfig, RobotNamesConfig
from quad.config.fields import short

DEFAULT_ROBOT = "go2"
"""The robot of a log that names none (every collection before robots were recorded)."""


def robot_record(robot: RobotConfig, *, always: bool = True) -> dict:
    """The metadata keys naming ``robot`` (its model and names); with ``always=False``, none for the
    packaged Go2 under the default names."""
    from quad.robot.mjcf import MENAGERIE_NAMES

    if not always and robot.model == DEFAULT_ROBOT and robot.names == MENAGERIE_NAMES:
        return {}
    return {"robot": robot.model, "robot_names": dataclasses.asdict(robot.names)}


def logged_robot(meta: dict) -> tuple[str, RobotNamesConfig]:
    """(robot.model, robot.names) of a logged rollout's metadata; the model is loaded once, so a path
    that is gone or a file that is not a robot is refused here (ConfigError naming it)."""
    from quad.robot.mjcf import MENAGERIE_NAMES, load_robot

    model = meta.get("robot", DEFAULT_ROBOT)
    names = meta.get("robot_names")
    try:
        names = MENAGERIE_NAMES if names is None else RobotNamesConfig(
            legs=tuple(names["legs"]), parts=tuple(names["parts"]), joint=str(names["joint"]),
            foot_site=str(names["foot_site"]))
        load_robot(str(model), names)
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"the log's robot_names: {short(names)} ({exc})") from None
    return str(model), names
