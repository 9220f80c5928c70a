import subprocess
import sys

import pytest
import yaml

from quad.config import STATE_NAMES, ConfigError, load_params, q_from_set


def _write(tmp_path, params_path, edit):
    raw = yaml.safe_load(params_path.read_text())
    edit(raw)
    out = tmp_path / "params.yaml"
    out.write_text(yaml.safe_dump(raw))
    return out


def test_defaults_are_table_i(params):
    assert params.robot.mass_kg == 15.098
    assert params.robot.com_B_m == (-0.01, 0.0, -0.021)
    assert params.robot.inertia_B_kgm2 == (0.19, 0.49, 0.53)
    assert params.mpc.horizon_steps == 15
    assert params.mpc.step_s == 0.0234
    assert params.ticks_per_mpc == 13


def test_q_sets_are_named_mappings(params):
    assert q_from_set(params, "manual") == [30, 30, 400, 70, 70, 50, 100, 100, 100, 7, 7, 1]
    tables = dict(zip(STATE_NAMES, q_from_set(params, "manual_tables_order"), strict=True))
    assert (tables["pz"], tables["roll"], tables["wz"], tables["vx"]) == (400, 100, 1, 70)
    assert "reference" in params.mpc.q_sets
    with pytest.raises(ConfigError, match="no Q set named 'best'"):
        q_from_set(params, "best")


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda r: r["mpc"].update(horizon_steps=0), "mpc.horizon_steps: 0 is outside"),
        (lambda r: r["mpc"].update(horizon_steps=2.5), "mpc.horizon_steps: expected an integer"),
        (lambda r: r["robot"].update(mass_kg="heavy"), "robot.mass_kg: expected a float, got 'heavy'"),
        (lambda r: r["robot"].update(com_B_m=[0, 0]), "robot.com_B_m: expected 3 numbers"),
        (lambda r: r["sim"].update(tick=1), "sim.tick: unknown key"),
        (lambda r: r["gait"].update(kind="gallop"), "gait.kind: 'gallop' is not one of"),
        (lambda r: r["swing"].pop("apex_height_m"), "swing.apex_height_m: missing"),
        (lambda r: r["sim"].update(control_tick_s=0.002), "sim.control_tick_s: 0.002 does not divide"),
        (lambda r: r["mpc"]["q_sets"]["reference"].update(yaw=-1), "mpc.q_sets.reference.yaw: -1"),
        (lambda r: r["mpc"]["q_sets"]["reference"].pop("vz"), "mpc.q_sets.reference.vz: missing"),
        (lambda r: r["mpc"]["q_sets"]["reference"].update(Q13=1), "mpc.q_sets.reference.Q13: unknown"),
        (lambda r: r["mpc"].update(force_z_min_N=500.0), "mpc.force_z_min_N: 500.0 must be below"),
        (lambda r: r["gait"].update(stance_segments=20), "gait.stance_segments: 20 exceeds"),
        (lambda r: r["mpc"].update(r_weight=float("nan")), "mpc.r_weight: must be finite"),
    ],
)
def test_bad_values_name_the_field(tmp_path, params_path, edit, needle):
    bad = _write(tmp_path, params_path, edit)
    with pytest.raises(ConfigError) as err:
        load_params(bad)
    assert needle in str(err.value)
    assert str(bad) in str(err.value)


def test_malformed_and_missing_files(tmp_path):
    broken = tmp_path / "broken.yaml"
    broken.write_text("robot: [unclosed\n")
    with pytest.raises(ConfigError, match="malformed YAML"):
        load_params(broken)
    with pytest.raises(ConfigError, match="cannot read params file"):
        load_params(tmp_path / "absent.yaml")
    listed = tmp_path / "list.yaml"
    listed.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_params(listed)


def test_cli_reports_bad_params_in_one_line(tmp_path, params_path):
    bad = _write(tmp_path, params_path, lambda r: r["mpc"].update(friction_coefficient=9.0))
    proc = subprocess.run([sys.executable, "-m", "quad.cli", "sim", "--vx", "0", "--vy", "0", "--params", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "mpc.friction_coefficient: 9.0 is outside [0.05, 2.0]" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


def test_cli_rejects_bad_q(params_path):
    for q in ("1,2,3", "a,b,c,d,e,f,g,h,i,j,k,l", "1,1,1,1,1,1,1,1,1,1,1,-1", "nosuchset"):
        proc = subprocess.run([sys.executable, "-m", "quad.cli", "sim", "--vx", "0", "--vy", "0", "--q", q,
                               "--params", str(params_path)], capture_output=True, text=True)
        assert proc.returncode == 2, q
        assert "--q:" in proc.stderr and "Traceback" not in proc.stderr


def test_unknown_section_and_report_names(tmp_path, params_path):
    bad = _write(tmp_path, params_path, lambda r: r.update(colect={"n": 1}))
    with pytest.raises(ConfigError, match="colect: unknown key"):
        load_params(bad)
    bad = _write(tmp_path, params_path, lambda r: r["controller_report"].update(q_sets=["best"]))
    with pytest.raises(ConfigError, match=r"controller_report\.q_sets: 'best' is not in mpc\.q_sets"):
        load_params(bad)


def test_cli_json_prints_one_object(params_path):
    import json

    proc = subprocess.run([sys.executable, "-m", "quad.cli", "sim", "--vx", "0.3", "--vy", "-0.2", "--duration", "0.5",
                           "--q", "manual", "--params", str(params_path), "--json"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    for key in ("fell", "duration_s", "mean_velocity", "mean_height", "max_tilt", "desired_height", "error_norms",
                "composite", "mpc_solve_ms_median", "mpc_failures", "wall_s"):
        assert key in out, key
    assert set(out["error_norms"]) == set(STATE_NAMES)
    assert isinstance(out["fell"], bool) and len(out["mean_velocity"]) == 2


# ----------------------------------------------------------------------------- strict YAML (in process)


def test_duplicate_keys_name_the_key_and_both_lines(tmp_path, params_path):
    text = params_path.read_text()
    line = next(i for i, ln in enumerate(text.splitlines(), 1) if ln.startswith("  mass_kg:"))
    bad = tmp_path / "dup.yaml"
    bad.write_text(text.replace("  mass_kg:", "  mass_kg: 1.0\n  mass_kg:", 1))
    with pytest.raises(ConfigError, match=rf"'mass_kg': duplicate key \(lines {line} and {line + 1}\)"):
        load_params(bad)


def test_same_key_in_two_mappings_is_fine():
    from quad.config.yaml_strict import parse_yaml

    assert parse_yaml(b"a: {x: 1}\nb: {x: 2}\n") == {"a": {"x": 1}, "b": {"x": 2}}


@pytest.mark.parametrize("text, needle", [
    (b"a: &x 1\nb: 2\n", "YAML anchor 'x' refused"),
    (b"a: *x\n", "YAML alias 'x' refused"),
    (b"a: [1, &y [2]]\n", "line 1: YAML anchor 'y'"),
    (b"a:\n  b:\n    <<: *base\n", "line 3: YAML alias 'base'"),
    (b"x" * ((1 << 20) + 1), "at most 1048576 bytes"),
    (b"a: 1\n\0", "NUL byte at offset 5"),
    (b"a: \xff\n", "byte 0xff at offset 3"),
    (b"a: " + b"[" * 40 + b"]" * 40, "nested deeper than 32"),
    (b"a: [1, 2\n", "malformed YAML: line 2"),
])
def test_strict_yaml_refuses(text, needle):
    from quad.config.yaml_strict import parse_yaml

    with pytest.raises(ConfigError) as err:
        parse_yaml(text)
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_messages_show_a_short_excerpt_of_a_huge_value(tmp_path, params_path):
    from quad.config.fields import short

    assert short("x" * 10) == repr("x" * 10)
    assert short("x" * 1000) == repr("x" * 1000)[:60] + "... (1002 chars)"
    assert short(10 ** 5000).startswith("<int>")  # too long for repr: named by type
    bad = tmp_path / "long.yaml"
    bad.write_text(params_path.read_text().replace("  kind: trot", "  kind: [" + "1, " * 100_000 + "1]", 1))
    with pytest.raises(ConfigError) as err:
        load_params(bad)
    assert str(err.value).startswith(f"{bad}: gait.kind: [1, 1") and len(str(err.value)) < 300


def test_a_run_takes_its_robots_and_gaits_reference_q_set(params):
    import dataclasses

    from quad.config.tree import reference_q_set

    def on(model="go2", gait="trot", q_sets=params.mpc.q_sets):
        return dataclasses.replace(params, robot=dataclasses.replace(params.robot, model=model),
                                   gait=dataclasses.replace(params.gait, kind=gait),
                                   mpc=dataclasses.replace(params.mpc, q_sets=q_sets))

    assert reference_q_set(params) == "reference"
    assert reference_q_set(on(model="a1")) == "reference_a1"
    assert reference_q_set(on(gait="bound")) == "reference_bound"
    assert reference_q_set(on(model="a1", gait="stand")) == "reference_a1"           # the robot's set first
    assert reference_q_set(on(model="a1", gait="bound")) == "reference_a1_bound"     # its gait's, if there is one
    assert reference_q_set(on(model="a1", gait="pace")) == "reference_a1_pace"
    assert reference_q_set(on(model="my_robot.xml", gait="pace")) == "reference_pace"
    without = {k: v for k, v in params.mpc.q_sets.items() if k != "reference_bound"}
    assert reference_q_set(on(gait="bound", q_sets=without)) == "reference"


def test_bound_refuses_a_lateral_command_beyond_its_range(params):
    import dataclasses

    from quad.config.commands import check_gait_command
    from quad.config.tree import GAIT_MAX_VY_MPS

    bound = dataclasses.replace(params, gait=dataclasses.replace(params.gait, kind="bound"))
    limit = GAIT_MAX_VY_MPS["bound"]
    check_gait_command(bound, [(0.7, limit), (-0.7, -limit), (0.0, 0.0)], "--vx/--vy")
    check_gait_command(params, [(0.7, 0.6)], "--vx/--vy")           # trot: any lateral command
    with pytest.raises(ConfigError, match=r"^collect.vy_range_mps: gait.kind is bound, which follows \|vy\| up to "
                                          r"0.3 m/s, not the command \(0, -0.6\) m/s"):
        check_gait_command(bound, [(0.0, 0.0), (0.0, -0.6)], "collect.vy_range_mps")


def test_a_robots_own_gait_range_refuses_for_that_robot_only(params):
    """The A1 pacing follows |vy| up to 0.3 m/s (ROBOT_GAIT_MAX_VY_MPS); the Go2 pacing any."""
    import dataclasses

    from quad.config.commands import check_gait_command
    from quad.config.tree import ROBOT_GAIT_MAX_VY_MPS, gait_max_vy_mps

    def on(robot, kind):
        return dataclasses.replace(params, gait=dataclasses.replace(params.gait, kind=kind),
                                   robot=dataclasses.replace(params.robot, model=robot))

    assert gait_max_vy_mps("pace", "a1") == ROBOT_GAIT_MAX_VY_MPS[("a1", "pace")] == 0.3
    assert gait_max_vy_mps("pace", "go2") is None and gait_max_vy_mps("bound", "a1") == 0.3
    check_gait_command(on("go2", "pace"), [(0.0, 0.6)], "--vx/--vy")
    check_gait_command(on("a1", "pace"), [(0.7, 0.3), (-0.7, -0.3)], "--vx/--vy")
    check_gait_command(on("a1", "trot"), [(0.0, 0.6)], "--vx/--vy")
    with pytest.raises(ConfigError, match=r"^--vx/--vy: gait.kind is pace on robot.model a1, which follows \|vy\| up "
                                          r"to 0.3 m/s, not the command \(0, 0.6\) m/s: keep \|vy\| <= 0.3 or "
                                          r"choose trot$"):
        check_gait_command(on("a1", "pace"), [(0.0, 0.6)], "--vx/--vy")


def test_stand_refuses_a_moving_command(params):
    import dataclasses

    from quad.config.commands import check_gait_command

    stand = dataclasses.replace(params, gait=dataclasses.replace(params.gait, kind="stand"))
    check_gait_command(stand, [(0.0, 0.0)], "--vx/--vy")
    check_gait_command(params, [(0.5, 0.2)], "--vx/--vy")
    with pytest.raises(ConfigError, match=r"--vx/--vy: gait.kind is stand .* \(0.5, 0\) m/s"):
        check_gait_command(stand, [(0.0, 0.0), (0.5, 0.0)], "--vx/--vy")
