"""quad.surrogate.ensemble and train_ensemble: members differ, same seeds same bytes, files load without pickle,
the optimiser's pessimism moves Q, ensemble 0 is refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import polars as pl
import pytest
from tiny_config import tiny_raw

from quad.columns import INPUT_COLUMNS, NORM_COLUMNS
from quad.config import ConfigError, params_from_dict
from quad.study.grid import best_per_node
from quad.study.optimise import optimise
from quad.study.train import train_ensemble
from quad.surrogate.ensemble import Ensemble


def _frame(n: int = 200) -> pl.DataFrame:
    rng = np.random.default_rng(0)
    q = rng.uniform(0.1, 100.0, size=(n, 12))
    desired = np.zeros((n, 12))
    desired[:, 9], desired[:, 10] = rng.uniform(-0.6, 0.6, n), rng.uniform(-0.6, 0.6, n)
    desired[:, 5] = 0.27
    norms = np.abs(np.log(q[:, :12]) - 1.0) * 0.1 + 1.0
    frame = {c: q[:, j] if j < 12 else desired[:, j - 12] for j, c in enumerate(INPUT_COLUMNS)}
    frame.update({c: norms[:, j % 12] for j, c in enumerate(NORM_COLUMNS)})
    frame["e_composite"] = np.linalg.norm(norms[:, :10], axis=1)
    split = np.array(["train"] * 160 + ["val"] * 20 + ["test"] * 20)
    return pl.DataFrame({**frame, "split": split, "fell": np.zeros(n, bool), "rollout_id": np.arange(n)})


def test_members_differ_same_seed_same_bytes_and_files_roundtrip(tmp_path):
    cfg = params_from_dict(tiny_raw()).train
    cfg = dataclasses.replace(cfg, ensemble=3, max_epochs=4, patience=4)
    frame = _frame()
    a, _, metrics = train_ensemble(frame, cfg, log=lambda line: None)
    b, _, _ = train_ensemble(frame, cfg, log=lambda line: None)
    x = frame.filter(pl.col("split") == "test").select(INPUT_COLUMNS).to_numpy()
    assert np.array_equal(a.predict_members(x), b.predict_members(x))
    per = a.predict_members(x)
    assert per.shape == (3, 20, 13) and not np.array_equal(per[0], per[1])
    assert np.allclose(a.predict(x), per.mean(axis=0), atol=1e-5)
    assert a.seeds == [cfg.seed, cfg.seed + 1, cfg.seed + 2] and len(metrics["members"]) == 3
    assert "ensemble_test_mse" in metrics
    a.save(tmp_path / "e")
    loaded = Ensemble.load(tmp_path / "e")
    assert np.array_equal(loaded.predict(x), a.predict(x))
    (tmp_path / "e/ensemble.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match=r"ensemble\.json: format"):
        Ensemble.load(tmp_path / "e")


def test_members_in_processes_equal_members_in_this_process():
    """threads 2: two spawned one-thread processes; threads 1: one after another here. Same bytes,
    and every member's log lines reach the caller."""
    cfg = dataclasses.replace(params_from_dict(tiny_raw()).train, ensemble=3, max_epochs=4, patience=4)
    frame = _frame()
    here, _, m_here = train_ensemble(frame, dataclasses.replace(cfg, threads=1), log=lambda line: None)
    lines: list[str] = []
    pooled, _, m_pooled = train_ensemble(frame, dataclasses.replace(cfg, threads=2), log=lines.append)
    x = frame.filter(pl.col("split") == "test").select(INPUT_COLUMNS).to_numpy()
    assert np.array_equal(here.predict_members(x), pooled.predict_members(x))
    assert m_here == m_pooled
    assert {line.split("]")[0] for line in lines} == {"[member 0", "[member 1", "[member 2"}
    assert sum("epoch 1:" in line for line in lines) == 3


def test_uncertainty_weight_changes_the_optimised_q():
    params = params_from_dict(tiny_raw())
    cfg = dataclasses.replace(params.train, ensemble=2, max_epochs=3)
    frame = _frame()
    ensemble, _, _ = train_ensemble(frame, cfg, log=lambda line: None)
    grid = best_per_node(frame.with_columns(pl.col("d_vx"), pl.col("d_vy")), params.grid)
    plain, _ = optimise(params, grid, ensemble, params.optimise, log=lambda line: None)
    pess = dataclasses.replace(params.optimise, uncertainty_weight=5.0)
    cautious, _ = optimise(params, grid, ensemble, pess, log=lambda line: None)
    assert not plain["q_roll"].equals(cautious["q_roll"])


def test_ensemble_zero_is_refused():
    raw = tiny_raw()
    raw["train"]["ensemble"] = 0
    with pytest.raises(ConfigError, match=r"train\.ensemble"):
        params_from_dict(raw)
