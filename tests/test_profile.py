"""Command profiles (quad.sim.profile): interpolation, built-ins, malformed tables, and a rollout that follows one."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest

from quad.cli import main
from quad.columns import Q_COLUMNS
from quad.config import load_params, q_from_set
from quad.sim.profile import BUILTINS, STEP_NODES_MPS, ProfileError, from_columns, load_profile, resolve
from quad.sim.rollout import rollout
from quad.store.q_table import QSchedule
from tests.tiny_config import REPO


@pytest.fixture(scope="module")
def params():
    return load_params(REPO / "params.yaml")


def test_command_equals_the_table_at_knots_and_is_linear_between():
    t, vx, vy = [0.0, 1.0, 2.5, 4.0], [0.0, 0.6, -0.2, -0.2], [0.1, 0.0, 0.3, -0.4]
    p = from_columns("t", t, vx, vy)
    np.testing.assert_array_equal(p.sample(np.array(t)), np.stack([vx, vy], axis=1))
    for k in range(3):
        for f in (0.25, 0.5, 0.9):
            tm = t[k] + f * (t[k + 1] - t[k])
            want = [vx[k] + f * (vx[k + 1] - vx[k]), vy[k] + f * (vy[k + 1] - vy[k])]
            np.testing.assert_allclose(p(tm), want, atol=1e-12)
    np.testing.assert_array_equal(p(5.0), [vx[-1], vy[-1]])      # held after the last knot


def test_builtins_span_ten_seconds_and_the_steps_visit_the_paper_commands():
    for name in BUILTINS:
        p = resolve(name, 10.0)
        assert p.end_s == 10.0 and np.all(np.isfinite(p.v_xy_mps))
        np.testing.assert_array_equal(p(0.0), [0.0, 0.0])
    assert np.hypot(*resolve("figure8").v_xy_mps.T).max() == pytest.approx(0.6)
    assert resolve("ramp").v_xy_mps[:, 0].max() == 0.7
    visited = {tuple(v) for v in resolve("steps").v_xy_mps.tolist()}
    assert {(0.7, 0.0), (0.0, 0.2)} <= visited and set(STEP_NODES_MPS) <= visited


@pytest.mark.parametrize(("text", "suffix", "problem"), [
    ("t_s,vx_mps,vy_mps\n0,0,0\n2,0.5,0\n1,0.2,0\n", ".csv", "row 3: t_s = 1 does not come after 2"),
    ("t_s,vx_mps,vy_mps\n0,0,0\n1,nan,0\n", ".csv", "row 2: vx_mps = nan is not finite"),
    ("t_s,vx_mps\n0,0\n1,0.3\n", ".csv", "missing column vy_mps"),
    ("t_s,vx_mps,vy_mps\n0,0,0\n12,0.3,0\n", ".csv", "knot at t_s = 12 lies beyond the rollout's duration"),
    ("- {t_s: 0, vx_mps: 0, vy_mps: 0}\n- {t_s: 1, vx_mps: fast, vy_mps: 0}\n", ".yaml",
     "row 2: vx_mps = 'fast' is not a number"),
    ("t_s: [0, 1]\nvx_mps: [0, 0.2]\n", ".yaml", "missing column vy_mps"),
])
def test_a_malformed_profile_is_one_line_naming_the_problem_exit_2(tmp_path, capsys, text, suffix, problem):
    path = tmp_path / f"profile{suffix}"
    path.write_text(text)
    out = tmp_path / "run.mcap"
    assert main(["sim", "--profile", str(path), "--duration", "10", "--mcap", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and problem in err and str(path) in err
    assert not out.exists()


def test_an_unknown_profile_name_is_an_error(capsys):
    assert main(["sim", "--profile", "zigzag"]) == 2
    assert "neither a built-in" in capsys.readouterr().err


def test_csv_and_yaml_tables_load_alike(tmp_path):
    (tmp_path / "a.csv").write_text("t_s, vx_mps, vy_mps\n0,0,0\n1.5,0.4,-0.1\n")
    (tmp_path / "b.yaml").write_text("t_s: [0, 1.5]\nvx_mps: [0, 0.4]\nvy_mps: [0, -0.1]\n")
    a, b = load_profile(tmp_path / "a.csv"), load_profile(tmp_path / "b.yaml")
    np.testing.assert_array_equal(a.time_s, b.time_s)
    np.testing.assert_array_equal(a.v_xy_mps, b.v_xy_mps)
    with pytest.raises(ProfileError, match="strictly increasing"):
        from_columns("x", [0, 0], [0, 0], [0, 0])


def _schedule_table(params) -> pl.DataFrame:
    """A 2 x 2 Q schedule on nodes vx {0, 0.7} x vy {0, 0.2}: the reference Q scaled per node."""
    q_ref = np.array(q_from_set(params, "reference"))
    rows = []
    for i, vx in enumerate((0.0, 0.7)):
        for j, vy in enumerate((0.0, 0.2)):
            rows.append({"node_vx": vx, "node_vy": vy,
                         **dict(zip(Q_COLUMNS, (q_ref * (1 + i + 2 * j)).tolist(), strict=True))})
    return pl.DataFrame(rows)


def test_the_schedule_switches_q_when_the_profile_crosses_nodes(params):
    schedule = QSchedule(_schedule_table(params))
    profile = from_columns("cross", [0.0, 0.2, 0.35, 0.7], [0.0, 0.0, 0.7, 0.7], [0.0, 0.0, 0.0, 0.0])
    r = rollout(params=params, q_diag=schedule(np.zeros(2)), command_xy=(0.0, 0.0), duration_s=0.7,
                q_schedule=schedule, profile=profile)
    assert not r.fell
    cmd = profile.sample(r.mpc_time_s)
    np.testing.assert_array_equal(r.mpc_reference[:, 9:11], cmd)       # the reference follows the profile
    q_ref = np.array(q_from_set(params, "reference"))
    at_start, at_end = cmd[:, 0] == 0.0, cmd[:, 0] == 0.7
    assert at_start.sum() >= 5 and at_end.sum() >= 5
    np.testing.assert_allclose(r.mpc_q[at_start], np.tile(q_ref, (at_start.sum(), 1)), rtol=1e-12)
    np.testing.assert_allclose(r.mpc_q[at_end], np.tile(2 * q_ref, (at_end.sum(), 1)), rtol=1e-12)
    between = ~at_start & ~at_end
    ratio = r.mpc_q[between, 0] / q_ref[0]
    assert np.all((ratio > 1) & (ratio < 2)) and np.all(np.diff(ratio) > 0)   # Q moves with the command


def test_quad_sim_profile_with_a_schedule_json_and_mcap(params, tmp_path, capsys):
    table = tmp_path / "q.parquet"
    _schedule_table(params).write_parquet(table)
    (tmp_path / "p.csv").write_text("t_s,vx_mps,vy_mps\n0,0,0\n0.3,0.4,0.1\n")
    out = tmp_path / "run.mcap"
    argv = ["sim", "--profile", str(tmp_path / "p.csv"), "--duration", "0.47", "--q-schedule", str(table), "--json",
            "--mcap", str(out), "--params", str(REPO / "params.yaml")]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["profile"] == str(tmp_path / "p.csv") and not summary["fell"]
    assert out.exists()
    assert main(["sim", "--profile", "ramp", "--vx", "0.1", "--vy", "0"]) == 2
    assert "not both" in capsys.readouterr().err
