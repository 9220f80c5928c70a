"""Closed-loop acceptance of the controller issue (marked slow; CI runs them).

The criteria are those of quad.sim.summary.WalkCriteria: over the second half of a
10 s trot, no fall, mean velocity within 0.1 m/s of the command on each axis, mean
COM height within 0.03 m of the desired height, |roll| and |pitch| never above 0.15 rad.
"""

import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from quad.cli_checks import on_robot
from quad.config import load_params, q_from_set
from quad.sampling import draw_q_and_command
from quad.sim.rollout import rollout
from quad.sim.summary import summarize, walks
from quad.study.controller_report import with_gait

pytestmark = pytest.mark.slow
PARAMS = str(Path(__file__).resolve().parents[1] / "params.yaml")
GRID = [(vx, vy) for vx in (-0.7, -0.35, 0.0, 0.35, 0.7) for vy in (-0.6, -0.3, 0.0, 0.3, 0.6)]


def _walk(job):
    q_name, command, duration, *gait_robot = job
    params = load_params(PARAMS)
    if len(gait_robot) > 1:
        params = on_robot(params, gait_robot[1])
    if gait_robot:
        params = with_gait(params, gait_robot[0])
    s = summarize(rollout(params=params, q_diag=np.array(q_from_set(params, q_name)), command_xy=command,
                          duration_s=duration), params)
    return command, s, walks(s, command)


def _random_q(job):
    index, duration = job
    params = load_params(PARAMS)
    q, command = draw_q_and_command(seed=1234, index=index, q_range=(0.1, 100.0), vx_range=(-0.7, 0.7),
                                    vy_range=(-0.6, 0.6))
    r = rollout(params=params, q_diag=q, command_xy=command, duration_s=duration)
    arrays = (r.state, r.reference, r.forces_W, r.tau_Nm, r.q, r.qd, r.p_foot_W, r.mpc_state)
    return r.fell, all(np.all(np.isfinite(a)) for a in arrays)


@pytest.fixture(scope="module")
def pool():
    with ProcessPoolExecutor(os.cpu_count()) as ex:
        yield ex


def test_reference_q_walks_the_whole_grid(pool):
    failures = [(c, p) for c, _, p in pool.map(_walk, [("reference", c, 10.0) for c in GRID]) if p]
    assert not failures, failures


def test_reference_q_walks_other_commands_in_range(pool):
    rng = np.random.default_rng(2026)
    commands = [(float(rng.uniform(-0.7, 0.7)), float(rng.uniform(-0.6, 0.6))) for _ in range(6)]
    failures = [(c, p) for c, _, p in pool.map(_walk, [("reference", c, 10.0) for c in commands]) if p]
    assert not failures, failures


def test_manual_q_walks_10_s_at_the_paper_nodes(pool):
    for command, s, _ in pool.map(_walk, [("manual", (0.7, 0.0), 10.0), ("manual", (0.0, 0.2), 10.0)]):
        assert not s["fell"], (command, s["fall_time_s"])
        assert abs(s["mean_velocity"][0] - command[0]) < 0.1 and abs(s["mean_velocity"][1] - command[1]) < 0.1


def test_random_q_rollouts_never_raise_or_nan(pool):
    """200 random Q for 5 s: a rollout is deterministic, so each holds the collection's 2 s rollout of the
    same job as its first ticks (the 2 s runs of this test were a prefix of these)."""
    results = list(pool.map(_random_q, [(i, 5.0) for i in range(200)], chunksize=5))
    assert len(results) == 200
    assert all(finite for _, finite in results)


@pytest.mark.parametrize(("gait", "commands"), [
    ("pace", [(0.0, 0.0), (0.7, 0.6), (-0.7, -0.6), (0.7, -0.6), (-0.35, 0.3)]),
    ("bound", [(0.0, 0.0), (0.7, 0.3), (-0.7, -0.3), (0.35, 0.0), (-0.35, 0.3)]),   # |vy| <= 0.3: its range
])
def test_pace_and_bound_walk_with_their_q_sets(pool, gait, commands):
    """No fall (the bound at (0, 0) fell under the trot's Q), height within 0.03 m, the commands tracked."""
    failures = [(c, p) for c, _, p in pool.map(_walk, [(f"reference_{gait}", c, 10.0, gait) for c in commands]) if p]
    assert not failures, failures


@pytest.mark.parametrize("gait", ["pace", "bound"])
def test_the_a1_paces_and_bounds_its_range_with_its_q_sets(pool, gait):
    """The packaged A1 (figures from its MJCF) under reference_a1_<gait>, at the corners of its
    range |vy| <= 0.3 and at rest: no fall, height within 0.03 m, tilt within 0.15 rad, tracked."""
    commands = [(0.0, 0.0), (0.7, 0.3), (-0.7, -0.3), (0.7, -0.3)]
    jobs = [(f"reference_a1_{gait}", c, 10.0, gait, "a1") for c in commands]
    failures = [(c, p) for c, _, p in pool.map(_walk, jobs) if p]
    assert not failures, failures
