"""Which robot a log holds: the ``robot``, ``robot_names`` and ``robot_files_sha256`` keys of a
rollout's MCAP metadata.

``quad sim`` records them for every run. A collection's shards (collect, robust_collect, the
tuners' and the refinement's evaluations) record them only for a robot other than the packaged
Go2 under the default names, so the study's Go2 shards keep their bytes; a log without the keys
is of that Go2. ``robot_files_sha256`` is the digest of the robot's files (quad.robot.files: the
MJCF, its includes and assets); every shard's fingerprint holds it too. ``quad view`` and the Rerun
recordings draw the robot :func:`logged_robot` names, and say so in a warning when the files at that
path today are not the ones logged (an edited trunk, another mesh): what is drawn is then not what
was simulated.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable

from quad.config import ConfigError
from quad.config.controller import STUDY_ROBOT, RobotConfig, RobotNamesConfig
from quad.config.fields import short

DEFAULT_ROBOT = STUDY_ROBOT
"""The robot of a log that names none (every collection before robots were recorded)."""


def robot_record(robot: RobotConfig, *, always: bool = True) -> dict:
    """The metadata keys naming ``robot`` (its model, names and files' digest); with ``always=False``,
    none for the packaged Go2 under the default names."""
    from quad.robot.mjcf import MENAGERIE_NAMES, load_robot

    if not always and robot.model == DEFAULT_ROBOT and robot.names == MENAGERIE_NAMES:
        return {}
    return {"robot": robot.model, "robot_names": dataclasses.asdict(robot.names),
            "robot_files_sha256": load_robot(robot.model, robot.names).digest}


def logged_robot(meta: dict, warn: Callable[[str], None] | None = None) -> tuple[str, RobotNamesConfig]:
    """(robot.model, robot.names) of a logged rollout's metadata; the model is loaded once, so a path
    that is gone or a file that is not a robot is refused here (ConfigError naming it). Where the log
    records its robot's digest and the files there now have another, ``warn`` gets one line saying so
    (by default it goes to stderr)."""
    from quad.robot.mjcf import MENAGERIE_NAMES, load_robot

    model = meta.get("robot", DEFAULT_ROBOT)
    names = meta.get("robot_names")
    try:
        names = MENAGERIE_NAMES if names is None else RobotNamesConfig(
            legs=tuple(names["legs"]), parts=tuple(names["parts"]), joint=str(names["joint"]),
            foot_site=str(names["foot_site"]))
        now = load_robot(str(model), names).digest
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"the log's robot_names: {short(names)} ({exc})") from None
    logged = meta.get("robot_files_sha256")
    if logged is not None and logged != now:
        (warn or _stderr)(f"warning: robot {short(model, 300)}: its files differ from those the log was simulated with "
                          f"(digest {str(logged)[:12]} logged, {now[:12]} now); the robot drawn is today's")
    return str(model), names


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
