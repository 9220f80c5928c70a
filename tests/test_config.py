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
