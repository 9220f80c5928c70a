"""One bound on Q everywhere, and a QP whose conditioning is checked before any simulation.

The hostile failures this guards against: a Q set of zeros with mpc.r_weight 0 (both inside
their declared bounds) ended in a ZeroDivisionError in the MPC's QP scaling, and ``--q`` with
weights of 1e308 (no upper bound there, while params capped Q at 1e6) did the same.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quad.config import STATE_NAMES, ConfigError, load_params, q_from_set
from quad.config.fields import Q_MAX
from quad.config.tree import qp_problem
from quad.control.conditioning import MAX_CONDITION, NOMINAL_FOOT_XY_B_M, condition_bound, nominal_b
from quad.reference.mpc import condense_reference

REPO = Path(__file__).resolve().parents[1]
GOOD = (REPO / "params.yaml").read_text()
Q_COLS = [f"q_{s}" for s in STATE_NAMES]


def _params_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "params.yaml"
    path.write_text(text)
    return path


def _with_r(text: str, r: str) -> str:
    assert "  r_weight: 1.0e-5" in text
    return text.replace("  r_weight: 1.0e-5", f"  r_weight: {r}", 1)


def _cli(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quad.cli", "sim", "--vx", "0.1", "--vy", "0", *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300,
                          env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1"})


def _one_line_exit_2(proc: subprocess.CompletedProcess, problem: str) -> None:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert len(lines) == 1, proc.stderr
    assert problem in lines[0], lines[0]
    assert proc.stdout == ""


def test_zero_r_weight_is_refused_naming_the_field(tmp_path):
    zeros = "    zeros: {" + ", ".join(f"{s}: 0" for s in STATE_NAMES) + "}\n"
    text = _with_r(GOOD, "0").replace("  q_sets:\n", "  q_sets:\n" + zeros, 1)
    with pytest.raises(ConfigError, match=r"mpc\.r_weight: 0\.0 makes the MPC's QP singular"):
        load_params(_params_file(tmp_path, text))


def test_tiny_r_weight_with_the_largest_q_is_refused_as_ill_conditioned(tmp_path):
    text = _with_r(GOOD, "1.0e-12")
    with pytest.raises(ConfigError, match=r"mpc\.r_weight and mpc\.q_sets\.\w+: r = 1e-12 .* ill-conditioned"):
        load_params(_params_file(tmp_path, text))


def test_the_study_params_pass_the_conditioning_check(params):
    for name in params.mpc.q_sets:
        assert qp_problem(params, q_from_set(params, name), name) is None
    assert qp_problem(params, np.full(12, Q_MAX), "--q") is None    # the bound itself is usable at r = 1e-5


def test_bound_is_the_exact_condition_number_at_the_nominal_stance_and_bounds_smaller_q(params):
    """condition_bound against the plain QP (condense_reference) at the same stance: equal at the upper
    corner, and an upper bound for Q below it."""
    mpc, robot = params.mpc, params.robot
    n = mpc.horizon_steps
    r_W = np.zeros((n, 4, 3))
    r_W[:, :, :2] = NOMINAL_FOOT_XY_B_M
    r_W[:, :, 2] = -mpc.desired_height_m
    b_qp = nominal_b(horizon_steps=n, step_s=mpc.step_s, height_m=mpc.desired_height_m, mass_kg=robot.mass_kg,
                     inertia_B=np.diag(robot.inertia_B_kgm2))
    rng = np.random.default_rng(0)
    for _ in range(3):
        q_hi = 10.0 ** rng.uniform(-2, 4, 12)
        qp = condense_reference(x0=np.zeros(13), x_ref=np.zeros((n, 12)), r_W=r_W, contacts=np.ones((n, 4), bool),
                                yaw=0.0, q_diag=q_hi, r_weight=mpc.r_weight, mass_kg=robot.mass_kg,
                                inertia_B=np.diag(robot.inertia_B_kgm2), dt=mpc.step_s)
        eig = np.linalg.eigvalsh(qp.P)
        bound = condition_bound(b_qp, q_hi, mpc.r_weight)
        assert bound == pytest.approx(eig[-1] / eig[0], rel=1e-6)
        below = q_hi * rng.uniform(0, 1, 12)
        qp = condense_reference(x0=np.zeros(13), x_ref=np.zeros((n, 12)), r_W=r_W, contacts=np.ones((n, 4), bool),
                                yaw=0.0, q_diag=below, r_weight=mpc.r_weight, mass_kg=robot.mass_kg,
                                inertia_B=np.diag(robot.inertia_B_kgm2), dt=mpc.step_s)
        eig = np.linalg.eigvalsh(qp.P)
        assert eig[-1] / eig[0] <= bound * (1 + 1e-9)


def test_cli_q_above_the_bound_is_one_line(tmp_path):
    (tmp_path / "params.yaml").write_text(GOOD)
    proc = _cli(tmp_path, "--q", ",".join(["1e308"] * 12))
    _one_line_exit_2(proc, "--q: weights must be at most 1e+06 (the bound of every Q), got roll=1e+308")


def test_cli_zero_q_with_zero_r_is_one_line(tmp_path):
    (tmp_path / "params.yaml").write_text(_with_r(GOOD, "0"))
    proc = _cli(tmp_path, "--q", ",".join(["0"] * 12))
    _one_line_exit_2(proc, "mpc.r_weight: 0.0 makes the MPC's QP singular")


def test_q_schedule_above_the_bound_is_one_line(tmp_path):
    (tmp_path / "params.yaml").write_text(GOOD)
    nodes = [(vx, vy) for vx in (-0.2, 0.2) for vy in (-0.1, 0.1)]
    table = pl.DataFrame({"node_vx": [a for a, _ in nodes], "node_vy": [b for _, b in nodes],
                          **{c: [1e308 if c == "q_yaw" else 10.0] * len(nodes) for c in Q_COLS}})
    table.write_parquet(tmp_path / "q.parquet")
    proc = _cli(tmp_path, "--q-schedule", "q.parquet")
    _one_line_exit_2(proc, "Q weights must be at most 1e+06 (the bound of every Q), row 0 has q_yaw = 1e+308")


def test_q_schedule_ill_conditioned_with_r_is_one_line(tmp_path):
    (tmp_path / "params.yaml").write_text(_with_r(GOOD, "1.0e-9"))
    nodes = [(vx, vy) for vx in (-0.2, 0.2) for vy in (-0.1, 0.1)]
    table = pl.DataFrame({"node_vx": [a for a, _ in nodes], "node_vy": [b for _, b in nodes],
                          **{c: [1e6] * len(nodes) for c in Q_COLS}})
    table.write_parquet(tmp_path / "q.parquet")
    proc = _cli(tmp_path, "--q-schedule", "q.parquet")
    _one_line_exit_2(proc, "mpc.r_weight and --q-schedule: r = 1e-09 with Q up to 1e+06")


def test_tuner_search_space_shares_the_bound():
    from quad.methods.tuners import RandomTuner

    with pytest.raises(ValueError, match="the Q bound"):
        RandomTuner(budget=4, q_range=(0.1, 10 * Q_MAX), seed=0, batch=2)


# ----------------------------------------------------------------------------- property


_LOG_Q = st.one_of(st.just(None), st.floats(-6.0, 6.0))          # None: a weight of exactly 0
_R = st.one_of(st.just(0.0), st.floats(-9.0, 0.0).map(lambda e: 10.0 ** e))


@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(log_q=st.lists(_LOG_Q, min_size=12, max_size=12), r_weight=_R,
       vx=st.floats(-0.7, 0.7), vy=st.floats(-0.6, 0.6))
def test_controller_never_raises_for_any_accepted_q_r_and_command(params, log_q, r_weight, vx, vy):
    """Q, R and commands drawn within their declared bounds: either the conditioning check refuses
    them (one line naming mpc.r_weight), or a closed-loop rollout runs without raising and keeps
    finite forces inside the friction cone."""
    import dataclasses

    from quad.sim.rollout import rollout

    q = np.array([0.0 if e is None else min(10.0 ** e, Q_MAX) for e in log_q])
    p = dataclasses.replace(params, mpc=dataclasses.replace(params.mpc, r_weight=r_weight))
    problem = qp_problem(p, q, "--q")
    if r_weight == 0.0 or condition_bound(nominal_b(
            horizon_steps=p.mpc.horizon_steps, step_s=p.mpc.step_s, height_m=p.mpc.desired_height_m,
            mass_kg=p.robot.mass_kg, inertia_B=np.diag(p.robot.inertia_B_kgm2)), q, r_weight) > MAX_CONDITION:
        assert problem is not None and "mpc.r_weight" in problem
        return
    assert problem is None
    result = rollout(params=p, q_diag=q, command_xy=(vx, vy), duration_s=0.3)
    forces = result.forces_mpc_W
    assert np.all(np.isfinite(forces))
    mu = p.mpc.friction_coefficient
    fz = forces[..., 2]
    assert np.all(fz >= -1e-6)
    assert np.all(np.hypot(forces[..., 0], forces[..., 1]) <= np.sqrt(2) * mu * fz + 1e-6)
