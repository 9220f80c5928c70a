"""adaptive_tune's simulation method: one log-Q offset per load level over the robust schedule."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest
import torch
from tiny_config import tiny_raw

from quad.columns import NORM_COLUMNS, Q_COLUMNS
from quad.config import ConfigError, params_from_dict
from quad.store.load_q_table import LoadQSchedule
from quad.store.q_table import QSchedule
from quad.study import adaptive_offsets
from quad.study.adaptive_offsets import offset_table, offset_value, tune_offsets, tuning_commands, tuning_runs


def _robust_table(rng) -> pl.DataFrame:
    rows = [{"node_vx": vx, "node_vy": vy, "ix": i, "iy": j} for i, vx in enumerate((-0.5, 0.0, 0.5))
            for j, vy in enumerate((-0.3, 0.3))]
    q = rng.uniform(0.5, 50.0, size=(len(rows), 12))
    return pl.DataFrame(rows).with_columns(*(pl.Series(c, q[:, k]) for k, c in enumerate(Q_COLUMNS)))


def test_the_offset_table_scales_the_robust_schedule_per_level_and_interpolates_the_offsets_in_log_q():
    rng = np.random.default_rng(0)
    robust = _robust_table(rng)
    deltas = {0.0: np.zeros(12), 5.0: rng.normal(0, 0.5, 12), 10.0: rng.normal(0, 0.5, 12)}
    schedule = LoadQSchedule(offset_table(robust, deltas))
    fixed = QSchedule(robust)
    for command in (np.array([0.5, -0.3]), np.array([0.2, 0.1])):
        np.testing.assert_allclose(schedule(command, 0.0), fixed(command), rtol=1e-12)      # 0 kg: robust itself
        np.testing.assert_allclose(schedule(command, 10.0), fixed(command) * np.exp(deltas[10.0]), rtol=1e-12)
        between = fixed(command) * np.exp(0.25 * deltas[5.0] + 0.75 * deltas[10.0])         # 8.75 kg
        np.testing.assert_allclose(schedule(command, 8.75), between, rtol=1e-12)
        np.testing.assert_allclose(schedule(command, 14.0), schedule(command, 10.0), rtol=1e-12)  # clamped


def test_a_robust_table_without_the_grid_index_gives_the_same_schedule():
    """ix, iy are kept where the robust table has them (robust_offset's has), not required: a user's
    Q table of nodes and weights gives the same (command, load) schedule."""
    rng = np.random.default_rng(2)
    robust = _robust_table(rng)
    deltas = {0.0: np.zeros(12), 5.0: rng.normal(0, 0.5, 12)}
    with_index, without = offset_table(robust, deltas), offset_table(robust.drop("ix", "iy"), deltas)
    assert without.columns == [c for c in with_index.columns if c not in ("ix", "iy")]
    for command, load in ((np.array([0.5, -0.3]), 2.5), (np.array([0.2, 0.1]), 5.0)):
        np.testing.assert_array_equal(LoadQSchedule(without)(command, load), LoadQSchedule(with_index)(command, load))


def _rows(composite, e_pz, fell=None):
    n = len(composite)
    return pl.DataFrame({"vx": [0.3] * n, "vy": [0.0] * n, "seed_index": list(range(n)),
                         "e_composite": composite, "e_pz": e_pz, "fell": fell or [False] * n})


def test_the_offset_objective_is_the_paired_ratio_plus_falls_plus_the_height_penalty():
    params = params_from_dict(tiny_raw())
    t = params.robust.tune
    robust, manual = _rows([2.0, 4.0], [0.1, 0.1]), _rows([3.0, 3.0], [0.1, 0.1])
    assert offset_value(_rows([1.0, 3.0], [0.1, 0.1]), robust, manual, params) == pytest.approx(0.625)
    fell = _rows([1.0, 3.0], [0.1, 0.1], [True, False])
    assert offset_value(fell, robust, manual, params) == pytest.approx(0.625 + 0.5)
    high = 0.1 * (1.0 + t.height_margin + 0.2)                      # 20 points over the guard
    assert offset_value(_rows([1.0, 3.0], [high, high]), robust, manual, params) == pytest.approx(
        0.625 + t.penalty_weight * 0.2 ** 2)


def test_the_tuning_rollouts_carry_the_load_and_are_paired_across_candidates():
    params = params_from_dict(tiny_raw())
    q = {"a": np.full(12, 1.0), "b": np.full(12, 2.0)}
    runs = tuning_runs(params, 5.0, lambda c: q)
    assert len(runs) == 2 * len(params.adaptive.tune.commands_vx_mps) * params.adaptive.tune.seeds
    for a, b in zip(runs[::2], runs[1::2], strict=True):
        assert a.seed == b.seed and a.params == b.params and a.command == b.command
        assert a.params.sim.disturbance.payload_kg == 5.0


@pytest.mark.parametrize("load_input", ["known", "estimate"])
def test_tuning_resumes_from_its_journal_without_simulating_again(tmp_path, monkeypatch, load_input):
    raw = tiny_raw()
    raw["adaptive"]["tune"]["load_input"] = load_input
    params = params_from_dict(raw)
    robust = _robust_table(np.random.default_rng(1))
    journal = tmp_path / "journal.jsonl"
    first, _ = tune_offsets(params, robust, journal=journal, log=lambda line: None)
    assert len(journal.read_text().splitlines()) == params.adaptive.tune.generations
    assert set(first) == {0.0, 5.0} and not first[0.0].any()
    simulated = []
    real = adaptive_offsets.run_all
    monkeypatch.setattr(adaptive_offsets, "run_all", lambda runs, *a, **k: simulated.append(len(runs)) or real(
        runs, *a, **k))
    again, _ = tune_offsets(params, robust, journal=journal, log=lambda line: None)
    baselines = tuning_runs(params, 5.0, lambda c: {"robust": np.ones(12), "manual": np.ones(12)})
    assert simulated == [len(baselines)]                      # the baselines only: every generation replayed
    np.testing.assert_array_equal(again[5.0], first[5.0])
    whole = journal.read_text()
    journal.write_text(whole + '{"load_kg": 5.0, "gener')               # an interrupt mid-line
    again, _ = tune_offsets(params, robust, journal=journal, log=lambda line: None)
    assert journal.read_text() == whole
    np.testing.assert_array_equal(again[5.0], first[5.0])
    journal.write_text(whole + "{not json\n")
    with pytest.raises(ValueError, match=f"{journal}: line 3"):
        tune_offsets(params, robust, journal=journal, log=lambda line: None)


def test_unpaired_tuning_commands_are_refused_naming_the_field():
    raw = tiny_raw()
    raw["adaptive"]["tune"].update(commands_vx_mps=[0.3, 0.1], commands_vy_mps=[0.0])
    with pytest.raises(ConfigError, match=r"adaptive\.tune\.commands_vy_mps"):
        params_from_dict(raw)


def test_the_journal_lines_name_level_and_generation(tmp_path):
    params = params_from_dict(tiny_raw())
    robust = _robust_table(np.random.default_rng(2))
    journal = tmp_path / "j.jsonl"
    tune_offsets(params, robust, journal=journal, log=lambda line: None)
    rows = [json.loads(line) for line in journal.read_text().splitlines()]
    assert [(r["load_kg"], r["generation"]) for r in rows] == [(5.0, 0), (5.0, 1)]
    assert all(len(r["values"]) == params.adaptive.tune.population for r in rows)


def test_tuned_on_the_estimate_each_level_runs_the_schedule_with_the_levels_tuned_below_it(monkeypatch):
    raw = tiny_raw()
    raw["adaptive"]["tune"].update(loads_kg=[0.0, 2.5, 5.0], load_input="estimate")
    params = params_from_dict(raw)
    robust_table = _robust_table(np.random.default_rng(3))
    robust = QSchedule(robust_table)
    seen = []
    real = adaptive_offsets.run_all
    monkeypatch.setattr(adaptive_offsets, "run_all", lambda runs, *a, **k: seen.append(runs) or real(runs, *a, **k))
    deltas, _ = tune_offsets(params, robust_table, log=lambda line: None)
    baselines, *generations = seen
    assert all(r.q is not None and r.load_schedule is None for r in baselines)       # robust and manual: constant
    n = params.adaptive.tune.generations
    assert [{r.label("load_kg") for r in runs} for runs in generations] == [{2.5}] * n + [{5.0}] * n  # in turn
    command = np.array(tuning_commands(params)[0])
    for runs in generations:
        for r in runs:
            assert r.q is None and not r.oracle_load and r.params.sim.disturbance.payload_kg == r.label("load_kg")
            s = r.load_schedule
            np.testing.assert_allclose(s(command, 0.0), robust(command), rtol=1e-12)   # unloaded: the robust Q
            if r.label("load_kg") == 5.0:                # the tuned 2.5 kg offset below, the candidate's at 5 kg
                np.testing.assert_allclose(s(command, 2.5), robust(command) * np.exp(deltas[2.5]), rtol=1e-12)
            np.testing.assert_allclose(s(command, 50.0), s(command, r.label("load_kg")), rtol=1e-12)  # clamped
    tried = [r.load_schedule(command, 5.0) for runs in generations[n:] for r in runs]   # the answer: one of them
    assert any(np.allclose(q, robust(command) * np.exp(deltas[5.0]), rtol=1e-12) for q in tried)


class _FlatSurrogate:
    """A surrogate-shaped model: every norm 1 + mean_i (ln Q_i - 1)^2, no fall."""

    network = torch.nn.Sequential()

    def scaled_from_log_q(self, log_q, rest):
        norm = 1.0 + ((log_q - 1.0) ** 2).mean(dim=1)
        return torch.cat([norm[:, None].expand(-1, len(NORM_COLUMNS)), torch.zeros((len(log_q), 1))], dim=1)

    def unscale(self, scaled):
        return scaled


def test_the_surrogate_method_still_gives_a_schedule_over_command_and_load():
    from quad.study.adaptive_tune import adaptive_tune

    raw = tiny_raw()
    raw["adaptive"]["tune"]["method"] = "surrogate"
    raw["robust"]["tune"].update(iterations=20, samples=8)
    params = params_from_dict(raw)
    table, metrics = adaptive_tune(params, _FlatSurrogate(), 0.8, log=lambda line: None)
    assert sorted(table["load_kg"].unique().to_list()) == list(params.adaptive.tune.loads_kg)
    schedule = LoadQSchedule(table)
    assert np.isfinite(schedule(np.array([0.2, 0.0]), 2.5)).all() and set(metrics["levels"]) == {"0 kg", "5 kg"}
