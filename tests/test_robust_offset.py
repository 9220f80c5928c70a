"""robust_offset: one log-Q offset over the robust schedule, tuned in simulation under every condition."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest
from tiny_config import tiny_raw

from quad.columns import Q_COLUMNS
from quad.config import ConfigError, params_from_dict
from quad.methods import robust_validate
from quad.methods.robust_conditions import conditions
from quad.store.q_table import QSchedule
from quad.study import robust_offset
from quad.study.robust_offset import offset_table, offset_value, tune_offset, tuning_commands, tuning_runs


def _robust_table(rng) -> pl.DataFrame:
    rows = [{"node_vx": vx, "node_vy": vy, "ix": i, "iy": j, "pred_p_fall": 0.01}
            for i, vx in enumerate((-0.5, 0.0, 0.5)) for j, vy in enumerate((-0.3, 0.3))]
    q = rng.uniform(0.5, 50.0, size=(len(rows), 12))
    return pl.DataFrame(rows).with_columns(*(pl.Series(c, q[:, k]) for k, c in enumerate(Q_COLUMNS)))


def test_the_offset_table_scales_every_node_and_drops_the_robust_predictions():
    rng = np.random.default_rng(0)
    robust = _robust_table(rng)
    delta = rng.normal(0.0, 0.5, 12)
    table = offset_table(robust, delta)
    assert table.columns == ["node_vx", "node_vy", "ix", "iy", *Q_COLUMNS]
    for command in (np.array([0.5, -0.3]), np.array([0.2, 0.1])):
        np.testing.assert_allclose(QSchedule(table)(command), QSchedule(robust)(command) * np.exp(delta), rtol=1e-12)


def _rows(condition, composite, e_pz, fell=None, vx=0.3):
    n = len(composite)
    return pl.DataFrame({"condition": condition, "vx": [vx] * n, "vy": [0.0] * n, "seed_index": list(range(n)),
                         "e_composite": composite, "e_pz": e_pz, "fell": fell or [False] * n})


def test_the_objective_is_the_worst_condition_or_the_mean_plus_falls_plus_the_height_penalty():
    raw = tiny_raw()
    params = params_from_dict(raw)
    t = params.robust.tune
    manual = pl.concat([_rows(["nominal"] * 2, [2.0, 2.0], [0.1, 0.1]), _rows(["push"] * 2, [2.0, 2.0], [0.1, 0.1])])
    mine = pl.concat([_rows(["nominal"] * 2, [1.0, 1.0], [0.1, 0.1]), _rows(["push"] * 2, [3.0, 1.0], [0.1, 0.1])])
    assert offset_value(mine.reverse(), manual, params) == pytest.approx(1.0)     # push: (1.5 + 0.5) / 2; rows paired
    raw["robust"]["offset"]["objective"] = "mean"
    assert offset_value(mine, manual, params_from_dict(raw)) == pytest.approx(0.75)
    fell = mine.with_columns(pl.Series("fell", [True, False, False, False]))
    assert offset_value(fell, manual, params) == pytest.approx(1.0 + 0.25)
    high = 0.1 * (1.0 + t.height_margin + 0.2)                                    # 20 points over the guard
    assert offset_value(mine.with_columns(pl.lit(high).alias("e_pz")), manual, params) == pytest.approx(
        1.0 + t.penalty_weight * 0.2 ** 2)
    with pytest.raises(ValueError, match="not paired"):
        offset_value(mine.head(3), manual, params)
    two = pl.concat([_rows(["push"], [3.0], [0.1]), _rows(["push"], [1.0], [0.1], vx=0.6)])   # 1 condition, 2 commands
    both = pl.concat([_rows(["push"], [2.0], [0.1]), _rows(["push"], [2.0], [0.1], vx=0.6)])
    assert offset_value(two, both, params) == pytest.approx(1.0)          # pooled over the commands, not the worse one


def test_the_tuning_rollouts_cover_every_condition_paired_across_candidates_apart_from_the_validation():
    params = params_from_dict(tiny_raw())
    q = {"a": np.full(12, 1.0), "b": np.full(12, 2.0)}
    runs = tuning_runs(params, lambda c: q)
    o = params.robust.offset
    assert len(runs) == len(conditions(params)) * len(tuning_commands(params)) * o.seeds * 2
    assert {r.label("condition") for r in runs} == {name for name, _ in conditions(params)}
    for a, b in zip(runs[::2], runs[1::2], strict=True):
        assert a.seed == b.seed and a.params == b.params and a.command == b.command and a.q != b.q
    validation = {r.seed for r in robust_validate.runs_for(params, {})}
    assert not validation & {r.seed for r in runs}
    payloads = [r for r in runs if r.params.sim.disturbance.payload_kg > 0]
    assert payloads and all(r.params.sim.disturbance.payload_offset_B_m != (0.0, 0.0, 0.0) for r in payloads)


def test_unpaired_offset_commands_are_refused_naming_the_field():
    raw = tiny_raw()
    raw["robust"]["offset"].update(commands_vx_mps=[0.3, 0.1], commands_vy_mps=[0.0])
    with pytest.raises(ConfigError, match=r"robust\.offset\.commands_vy_mps"):
        params_from_dict(raw)
    raw = tiny_raw()
    raw["robust"]["offset"]["objective"] = "median"
    with pytest.raises(ConfigError, match=r"robust\.offset\.objective"):
        params_from_dict(raw)


def test_tuning_resumes_from_its_journal_without_simulating_again(tmp_path, monkeypatch):
    params = params_from_dict(tiny_raw())
    robust = _robust_table(np.random.default_rng(1))
    journal = tmp_path / "journal.jsonl"
    first, metrics = tune_offset(params, robust, journal=journal, log=lambda line: None)
    rows = [json.loads(line) for line in journal.read_text().splitlines()]
    assert [r["generation"] for r in rows] == list(range(params.robust.offset.generations))
    assert all(len(r["values"]) == params.robust.offset.population for r in rows)
    assert metrics["rollouts_simulated_this_run"] == metrics["rollouts"]
    assert metrics["objective"] == min(v for r in rows for v in r["values"])
    simulated = []
    real = robust_offset.run_all
    monkeypatch.setattr(robust_offset, "run_all", lambda runs, *a, **k: simulated.append(len(runs)) or real(
        runs, *a, **k))
    whole = journal.read_text()
    journal.write_text(whole.splitlines(keepends=True)[0] + '{"generation": 1, "val')    # cut off mid-line
    again, _ = tune_offset(params, robust, journal=journal, log=lambda line: None)
    per_candidate = len(tuning_runs(params, lambda c: {"manual": np.ones(12)}))
    assert simulated == [per_candidate, per_candidate * params.robust.offset.population]   # manual, generation 1
    np.testing.assert_array_equal(again, first)
    assert journal.read_text() == whole
    journal.write_text(whole + "{not json\n")
    with pytest.raises(ValueError, match=f"{journal}: line 3"):
        tune_offset(params, robust, journal=journal, log=lambda line: None)


def test_the_robust_conditions_are_the_twelve_of_the_report_in_order():
    """Written out, not derived: the conditions robust_validate, robust_offset and the README's
    "all twelve conditions" mean (params.yaml's robust.validate), nominal first."""
    from tiny_config import REPO

    from quad.config import load_params

    push = {"push_time_s": 1.0, "push_duration_s": 0.05, "push_random_direction": True}
    assert conditions(load_params(REPO / "params.yaml")) == [
        ("nominal", {}),
        ("payload 2.5 kg", {"payload_kg": 2.5}), ("payload 5 kg", {"payload_kg": 5.0}),
        ("payload 7.5 kg", {"payload_kg": 7.5}), ("payload 10 kg", {"payload_kg": 10.0}),
        ("friction 0.3", {"friction_coefficient": 0.3}), ("friction 0.45", {"friction_coefficient": 0.45}),
        ("push 10 N s", {"push_impulse_Ns": 10.0, **push}), ("push 20 N s", {"push_impulse_Ns": 20.0, **push}),
        ("push 30 N s", {"push_impulse_Ns": 30.0, **push}),
        ("payload 7.5 kg + friction 0.3", {"payload_kg": 7.5, "friction_coefficient": 0.3}),
        ("payload 7.5 kg + push 20 N s", {"payload_kg": 7.5, "push_impulse_Ns": 20.0, **push}),
    ]
