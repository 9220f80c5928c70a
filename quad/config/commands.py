"""The commands each stage gives, checked against the gait (quad.config.tree.gait_refusal) at once.

:func:`stage_commands` lists, by the params field that sets them, every constant command a stage
gives the robot, so that :func:`check_study` (stage `check_params`) refuses any of them before a
stage runs, and each stage checks its own with :func:`check_stage_commands`.
"""

from __future__ import annotations

from quad.config.fields import ConfigError
from quad.config.tree import GAIT_KINDS, Params, gait_refusal


def check_gait_command(p: Params, commands: list[tuple[float, float]], where: str) -> None:
    """Refuse, in one line, the first command that gait.kind cannot follow (:func:`gait_refusal`).

    Every place that takes a command from the user (quad sim, the controller_report grid, the
    ranges of collect and grid) refuses the combination with this one line.
    """
    for command in commands:
        reason = gait_refusal(p.gait.kind, command, p.robot.model)
        if reason is not None:
            raise ConfigError(f"{where}: {reason}")


def stage_commands(p: Params) -> list[tuple[str, list[tuple[float, float]]]]:
    """(field, commands (vx, vy) m/s) of every constant command a stage gives the robot: the grids
    (controller_report's, baselines' nodes; the corners of collect's and grid's ranges, enough for
    the gaits' limits, which bound |vy|) and the paired lists (validate's paper nodes, robustness,
    robust.validate, robust.offset, adaptive.tune, adaptive.validate)."""
    def grid(vx, vy):
        return [(float(x), float(y)) for x in vx for y in vy]

    def paired(section, vx="commands_vx_mps", vy="commands_vy_mps"):
        return [(float(x), float(y)) for x, y in zip(getattr(section, vx), getattr(section, vy), strict=False)]

    r, c, g, b = p.controller_report, p.collect, p.grid, p.baselines
    return [
        ("controller_report.vx_mps/vy_mps", grid(r.vx_mps, r.vy_mps)),
        ("collect.vx_range_mps/vy_range_mps", grid(c.vx_range_mps, c.vy_range_mps)),
        ("grid.vx_range_mps/vy_range_mps", grid(g.vx_range_mps, g.vy_range_mps)),
        ("baselines.nodes_vx_mps/nodes_vy_mps", grid(b.nodes_vx_mps, b.nodes_vy_mps)),
        ("validate.paper_nodes_vx_mps/paper_nodes_vy_mps",
         paired(p.validate, "paper_nodes_vx_mps", "paper_nodes_vy_mps")),
        ("robustness.commands_vx_mps/commands_vy_mps", paired(p.robustness)),
        ("robust.validate.commands_vx_mps/commands_vy_mps", paired(p.robust.validate)),
        ("robust.offset.commands_vx_mps/commands_vy_mps", paired(p.robust.offset)),
        ("adaptive.tune.commands_vx_mps/commands_vy_mps", paired(p.adaptive.tune)),
        ("adaptive.validate.commands_vx_mps/commands_vy_mps", paired(p.adaptive.validate)),
    ]


def check_study(p: Params) -> None:
    """The checks of params that stages make before their work, made at once (stage `check_params`):
    every command a stage will give (:func:`stage_commands`) against the gait, and controller_report's
    gaits. With load_params' checks and the command profiles' (quad.sim.profile_fields.check_profiles),
    nothing a stage would refuse later is left."""
    check_stage_commands(p)
    check_report_gaits(p)


def check_stage_commands(p: Params, prefix: str = "") -> None:
    """The commands of :func:`stage_commands` whose field starts with ``prefix``, against the gait
    (:func:`check_gait_command`)."""
    for where, commands in stage_commands(p):
        if where.startswith(prefix):
            check_gait_command(p, commands, where)


def check_report_gaits(p: Params) -> None:
    """controller_report.gaits: walking gaits, one Q set of mpc.q_sets each (gait_q_sets, in order)."""
    r = p.controller_report
    walking = [k for k in GAIT_KINDS if k != "stand"]
    bad = [k for k in r.gaits if k not in walking]
    if bad:
        raise ConfigError(f"controller_report.gaits: {bad[0]!r} is not a walking gait (one of {', '.join(walking)})")
    if len(r.gait_q_sets) != len(r.gaits):
        raise ConfigError(f"controller_report.gait_q_sets: {len(r.gait_q_sets)} Q sets for the "
                          f"{len(r.gaits)} gaits of controller_report.gaits (one each, in order)")
    missing = [q for q in r.gait_q_sets if q not in p.mpc.q_sets]
    if missing:
        raise ConfigError(f"controller_report.gait_q_sets: no Q set named {missing[0]!r} in mpc.q_sets")
