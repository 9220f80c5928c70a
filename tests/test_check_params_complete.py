"""check_params refuses every param that a later stage would refuse (after DVC removed its outputs):
the stages' own command lists and command profiles, checked against check_params's verdict on the
same params; every place in the package that refuses a param is one that check_params runs; the
named cases exit 2 in one line naming the field, with nothing written."""

from __future__ import annotations

import ast
import copy
import runpy
import subprocess
import sys

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tiny_config import REPO, tiny_raw

from quad.config import ConfigError, params_from_dict
from quad.config.commands import stage_commands
from quad.config.tree import gait_refusal
from quad.methods import adaptive_validate, baselines, profiles, robust_validate, robustness
from quad.sim.profile import ProfileError, resolve
from quad.study import adaptive_offsets, robust_offset, validate

CHECK = runpy.run_path(str(REPO / "stages/check_params.py"))["check"]

# Each stage's own list of the constant commands it gives (the functions the stages call).
STAGE_COMMANDS = {
    "baselines": baselines.nodes_for,
    "validate": validate.paper_node_commands,
    "robustness": robustness.commands,
    "robust_validate": robust_validate.commands,
    "robust_offset": robust_offset.tuning_commands,
    "adaptive_tune": adaptive_offsets.tuning_commands,
    "adaptive_validate": adaptive_validate.commands,
    "sensed_validate": lambda params: robust_validate.commands(params) + baselines.nodes_for(params),
}
# Each stage's own check of the command profiles it walks.
STAGE_PROFILES = {
    "profiles": profiles.profile_cases,
    "adaptive_validate": lambda params: adaptive_validate.profile_runs(params, []),
}


def _section(raw: dict, path: tuple[str, ...]) -> dict:
    for key in path:
        raw = raw[key]
    return raw


def _refusal(fn, params) -> str | None:
    try:
        fn(params)
    except ConfigError as exc:
        return str(exc)
    return None


COMMAND_SECTIONS = [("robustness",), ("robust", "validate"), ("robust", "offset"), ("adaptive", "tune"),
                    ("adaptive", "validate")]
PROFILE_FIELDS = [("profiles", "names"), ("profiles", "payload_profile"), ("adaptive", "validate", "profile")]


@st.composite
def hostile_raw(draw) -> dict:
    """tiny params under a drawn gait with every command and profile field valid for it but at most
    one (drawn): a command list with a lateral command past the gait's range, or a profile that is
    not there, is longer than its runs, or crabs past the gait's range."""
    raw = copy.deepcopy(TINY)
    gait = raw["gait"]["kind"] = draw(st.sampled_from(["trot", "pace", "bound"]))
    fine_vy = st.sampled_from([0.0, 0.2, -0.2])
    for path in COMMAND_SECTIONS:
        section = _section(raw, path)
        section["commands_vy_mps"] = [draw(fine_vy) for _ in section["commands_vx_mps"]]
    raw["validate"]["paper_nodes_vy_mps"] = [draw(fine_vy) for _ in raw["validate"]["paper_nodes_vx_mps"]]
    raw["baselines"]["nodes_vy_mps"] = [draw(st.sampled_from([0.0, 0.3, -0.3]))]     # grid nodes
    raw["profiles"]["names"] = [draw(st.sampled_from(["ramp", "steps"]))]
    raw["profiles"]["payload_profile"] = draw(st.sampled_from(["ramp", "steps"]))
    raw["adaptive"]["validate"]["profile"] = draw(st.sampled_from(["ramp", "steps"]))
    broken = draw(st.sampled_from([None, *COMMAND_SECTIONS, ("validate",), *PROFILE_FIELDS]))
    if broken in COMMAND_SECTIONS or broken == ("validate",):
        key = "paper_nodes_vy_mps" if broken == ("validate",) else "commands_vy_mps"
        values = _section(raw, broken)[key]
        values[draw(st.integers(0, len(values) - 1))] = draw(st.sampled_from([0.6, -0.5]))
    elif broken is not None:
        bad = draw(st.sampled_from(["no_such_profile", "figure8" if gait == "bound" else "no_such.csv",
                                    "short"]))
        *path, key = broken
        section = _section(raw, tuple(path))
        if bad == "short" and path == ["adaptive", "validate"]:     # the runs end before the last knot
            section.update(profile_duration_s=5.0, profile_at_s=2.0)
        elif bad == "short":
            section["duration_s"] = 5.0
        else:
            section[key] = [bad] if key == "names" else bad
    return raw


def _unwalkable(params) -> dict[str, list]:
    """{stage: the profiles (spec, run length s) it walks that do not resolve, fit or follow the gait},
    from the stages' own lists (profiles' cases; adaptive_validate's profile runs take v.profile)."""
    v = params.adaptive.validate
    walked = {"profiles": [(c.profile, params.profiles.duration_s) for c in profiles.profile_cases(params)],
              "adaptive_validate": [(v.profile, v.profile_duration_s)]}
    out = {}
    for stage, specs in walked.items():
        bad = []
        for spec, duration_s in specs:
            try:
                knots = resolve(spec, duration_s).v_xy_mps
            except ProfileError:
                bad.append(spec)
                continue
            if any(gait_refusal(params.gait.kind, (float(x), float(y)), params.robot.model) for x, y in knots):
                bad.append(spec)
        out[stage] = bad
    return out


TINY = tiny_raw()
# the ranges inside every gait's range (the report's grid is (0, 0)): the drawn fields decide
TINY["collect"]["vy_range_mps"] = [-0.3, 0.3]
TINY["grid"].update(vy_range_mps=[-0.3, 0.3], step_mps=0.3, vx_range_mps=[-0.6, 0.6])


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(hostile_raw())
def test_no_param_check_params_accepts_is_refused_by_a_stage(raw):
    """Where check_params accepts, no stage's own check refuses, every command a stage lists is one
    the gait follows and every profile a stage walks resolves, fits and follows the gait; where it
    refuses, in one line, a stage would have."""
    params = params_from_dict(raw)                          # load_params' checks pass on every draw
    verdict = _refusal(CHECK, params)
    late = {name: _refusal(fn, params) for name, fn in {**STAGE_COMMANDS, **{
        f"{k} profiles": f for k, f in STAGE_PROFILES.items()}}.items()}
    unfollowed = {name: [c for c in fn(params) if gait_refusal(params.gait.kind, c, params.robot.model)]
                  for name, fn in STAGE_COMMANDS.items() if late[name] is None}
    unwalkable = _unwalkable(params) if late["profiles profiles"] is None else {}
    if verdict is None:
        assert not any(late.values()), late
        assert not any(unfollowed.values()), unfollowed
        assert not any(unwalkable.values()), unwalkable
    else:
        assert "\n" not in verdict
        assert any(late.values()) or any(unfollowed.values()) or any(unwalkable.values()), verdict


def test_the_stage_command_fields_are_every_command_list_in_the_params():
    """stage_commands names every commands_vx_mps, nodes_vx_mps, vx_range_mps, vx_mps of the tree."""
    def fields(node, prefix=""):
        for key, value in node.items():
            if isinstance(value, dict):
                yield from fields(value, f"{prefix}{key}.")
            elif key.endswith(("vx_mps", "vx_range_mps")) and key != "push_vx_mps":
                yield f"{prefix}{key}"
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    named = {where.split("/")[0] for where, _ in stage_commands(params_from_dict(raw))}
    assert set(fields(raw)) == named


# Functions outside quad/config that refuse params with ConfigError, and why check_params need not
# run them: they check another stage's output or a log, not params.
DATA_CHECKS = {
    "quad/methods/schedules.py:tuner_schedule": "the baselines stage's tuned table covers the nodes",
    "quad/recording/robot_meta.py:logged_robot": "a log's robot record",
}
ENTRY_POINTS = ("quad/cli.py", "quad/cli_checks.py")           # quad sim's own flags, not params.yaml
# The checks a stage may call on its params: check_params runs each over every field.
SHARED_CHECKS = {"check_stage_commands", "check_profiles", "check_gait_command"}


def _refusing_functions() -> dict[str, set[str]]:
    """{module:function: the shared checks it calls, or {"raise"}} over quad/ but quad/config."""
    found: dict[str, set[str]] = {}
    for path in sorted((REPO / "quad").rglob("*.py")):
        rel = str(path.relative_to(REPO))
        if rel.startswith("quad/config/") or rel in ENTRY_POINTS:
            continue
        for fn in ast.walk(ast.parse(path.read_text())):
            if not isinstance(fn, ast.FunctionDef) or fn.name in SHARED_CHECKS:      # check_params's own
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.Raise) and node.exc is not None and "ConfigError(" in ast.unparse(node.exc):
                    found.setdefault(f"{rel}:{fn.name}", set()).add("raise")
                if isinstance(node, ast.Call) and ast.unparse(node.func) in SHARED_CHECKS:
                    found.setdefault(f"{rel}:{fn.name}", set()).add(ast.unparse(node.func))
    return found


def test_every_check_a_stage_makes_on_its_params_is_one_check_params_makes():
    found = _refusing_functions()
    raising = {name for name, calls in found.items() if "raise" in calls}
    assert raising == set(DATA_CHECKS), "a stage refuses a param that check_params does not check: " \
        f"{sorted(raising - set(DATA_CHECKS))} (move the check to quad/config or a shared check)"
    shared = {name for name, calls in found.items() if calls & SHARED_CHECKS}
    assert "quad/study/robust_offset.py:tuning_commands" in shared       # the walk sees the stages
    check_source = (REPO / "stages/check_params.py").read_text() + (REPO / "quad/config/commands.py").read_text()
    assert "check_stage_commands(p)\n" in check_source and "check_profiles(params)\n" in check_source  # all fields


CASES = [
    ("adaptive.validate.profile", lambda raw: raw["adaptive"]["validate"].update(profile="no_such_profile")),
    ("profiles.names", lambda raw: raw["profiles"].update(names=["ramp", "no_such_profile"])),
    ("profiles.payload_profile", lambda raw: raw["profiles"].update(payload_profile="missing.csv")),
    ("adaptive.validate.profile", lambda raw: raw["adaptive"]["validate"].update(profile_duration_s=5.0)),
    ("robust.offset.commands_vx_mps/commands_vy_mps",
     lambda raw: (raw["gait"].update(kind="bound"), raw["robust"]["offset"].update(commands_vy_mps=[0.6]))),
    ("adaptive.tune.commands_vx_mps/commands_vy_mps",
     lambda raw: (raw["gait"].update(kind="bound"), raw["adaptive"]["tune"].update(commands_vy_mps=[-0.5]))),
    ("profiles.names figure8", lambda raw: (raw["gait"].update(kind="bound"), raw["profiles"].update(
        names=["figure8"]))),
]


@pytest.mark.parametrize(("field", "edit"), CASES, ids=[f"{i}-{c[0]}" for i, c in enumerate(CASES)])
def test_check_params_refuses_a_late_read_param_in_one_line_naming_it(tmp_path, field, edit):
    raw = copy.deepcopy(TINY)
    edit(raw)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    done = subprocess.run([sys.executable, str(REPO / "stages/check_params.py"), "params.yaml", "stamp.txt"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    line, = done.stderr.strip().splitlines()
    assert field in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["params.yaml"]


def test_the_base_of_these_cases_passes():
    CHECK(params_from_dict(copy.deepcopy(TINY)))
