"""The robust surrogate and the robust tuning: falls as failures, a risky region kept out of."""

from __future__ import annotations

import dataclasses

import numpy as np
import polars as pl
import pytest
import torch
from tiny_config import tiny_raw

from quad.columns import DESIRED_COLUMNS, NORM_COLUMNS, Q_COLUMNS
from quad.config import STATE_NAMES, params_from_dict
from quad.sim.disturbance_draw import DRAW_COLUMNS, draw_disturbance
from quad.study.robust_train import auc, train_robust
from quad.study.robust_tune import grid_nodes, robust_tune, tune_draws
from quad.surrogate.model_file import ModelFileError
from quad.surrogate.network import Surrogate, build_network
from quad.surrogate.robust_model import ROBUST_INPUTS, RobustSurrogate, disturbance_features

PZ = STATE_NAMES.index("pz")
MU = 0.8


def _params(payload_probability: float = 1.0, **tune):
    raw = tiny_raw()
    d = raw["robust"]["disturbances"]
    d["payload"].update(probability=payload_probability, mass_kg=[0.0, 10.0])
    d["friction"].update(probability=0.0)
    d["push"].update(probability=0.0)
    raw["robust"]["tune"].update({"samples": 200, "iterations": 400, "learning_rate": 0.05, "norm_margin": 100.0,
                                  "height_margin": 10.0, **tune})
    return params_from_dict(raw)


class RiskyRegion:
    """A surrogate-shaped analytic model: every norm 1 + (x - 1)^2 with x = ln Q_pz (its minimum at x = 1),
    and P(fall) = sigmoid(15 (0.5 + 1.5 payload / 10 - x)): safe at the minimum without a payload, a
    fall in two of three draws there under payloads ~ U[0, 10] kg, safe everywhere above x = 2."""

    network = torch.nn.Sequential()

    def scaled_from_log_q(self, log_q, rest):
        x, payload = log_q[:, PZ], rest[:, 2]
        norm = 1.0 + (x - 1.0) ** 2
        p = torch.sigmoid(15.0 * (0.5 + 1.5 * payload / 10.0 - x))
        return torch.cat([norm[:, None].expand(-1, len(NORM_COLUMNS)), p[:, None]], dim=1)

    def unscale(self, scaled):
        return scaled

    def fall_rate(self, x: np.ndarray, payloads: np.ndarray) -> np.ndarray:
        z = 15.0 * (0.5 + 1.5 * payloads[None, :] / 10.0 - x[:, None])
        return (1.0 / (1.0 + np.exp(-z))).mean(axis=1)


@pytest.mark.parametrize("objective", ["chance", "cvar"])
def test_the_robust_objective_keeps_out_of_the_risky_region_the_nominal_one_enters(objective):
    model = RiskyRegion()
    nominal = _params(payload_probability=0.0, max_fall_probability=1.0)     # no payload, no constraint
    robust = _params(objective=objective, max_fall_probability=0.05, fall_cost=5.0, cvar_tail=0.2)
    payloads = tune_draws(robust)["payload_kg"].to_numpy()
    assert payloads.std() > 2.0
    x = {}
    for name, params in (("nominal", nominal), ("robust", robust)):
        table, _ = robust_tune(params, model, MU, objective="chance" if name == "nominal" else None,
                               log=lambda line: None)
        x[name] = np.log(table["q_pz"].to_numpy())
    np.testing.assert_allclose(x["nominal"], 1.0, atol=0.05)                # the nominal minimum ...
    assert (model.fall_rate(x["nominal"], payloads) > 0.5).all()             # ... falls under the payloads
    assert (x["robust"] > 1.8).all()                                         # the robust Q keeps out
    assert (model.fall_rate(x["robust"], payloads) < 0.08).all()


def test_the_guard_holds_the_height_error_to_the_manual_qs():
    class HeightTrade(RiskyRegion):
        """The composite falls as Q_pz falls, the height error rises: an optimiser without a guard
        gives the height away."""

        def scaled_from_log_q(self, log_q, rest):
            x = log_q[:, PZ]
            out = torch.ones((len(x), len(NORM_COLUMNS) + 1))
            out = out.clone()
            out[:, PZ] = torch.exp(-0.5 * x)                  # height error grows as the pz weight shrinks
            out[:, -2] = 0.1 * x + 1.0                          # the composite shrinks with it
            out[:, -1] = 0.0
            return out

    model = HeightTrade()
    free = _params(payload_probability=0.0, height_margin=10.0)
    guarded = _params(payload_probability=0.0, height_margin=0.1)
    manual_x = np.log(50.0)
    manual_height = np.exp(-0.5 * manual_x)
    for params, bounded in ((free, False), (guarded, True)):
        table, _ = robust_tune(params, model, MU, log=lambda line: None)
        height = table["pred_e_pz"].to_numpy()
        if bounded:
            assert (height <= 1.1 * manual_height * 1.01).all() and table["guards_ok"].all()
        else:
            assert (height > 2.0 * manual_height).all()


class LoadTrade(RiskyRegion):
    """The composite 1 + m + d (0.5 - 0.1 m) over payload m in [0, 10] kg, d = ln Q_pz - ln 50 (the
    manual Q's): a larger pz weight helps above 5 kg and costs below. Every other norm is 1, no fall."""

    def scaled_from_log_q(self, log_q, rest):
        d, payload = log_q[:, PZ] - np.log(50.0), rest[:, 2]
        out = torch.ones((len(d), len(NORM_COLUMNS) + 1))
        out[:, -2] = 1.0 + payload + d * (0.5 - 0.1 * payload)
        out[:, -1] = 0.0
        return out


def test_a_per_draw_yardstick_puts_the_cvar_tail_where_q_loses_to_manual():
    model = LoadTrade()
    d = {}
    for yardstick in ("mean", "draw"):
        params = _params(objective="cvar", cvar_tail=0.2, yardstick=yardstick)
        table, _ = robust_tune(params, model, MU, log=lambda line: None)
        d[yardstick] = np.log(table["q_pz"].to_numpy()) - np.log(50.0)
    # divided by the manual Q's mean, the tail is the heaviest payloads: Q_pz runs to its bound,
    # 35 % worse than manual without a payload; divided at each draw, no draw may lose: manual's Q_pz
    assert (d["mean"] > 0.6).all()
    np.testing.assert_allclose(d["draw"], 0.0, atol=0.05)


def _synthetic_frame(n: int = 600, seed: int = 0) -> pl.DataFrame:
    """Rollouts of a made-up law: norms smooth in (ln Q, command, payload); a fall when the payload
    exceeds 5 kg and Q_pz is below 30."""
    params = _params()
    rng = np.random.default_rng(seed)
    q = rng.uniform(0.1, 100.0, size=(n, 12))
    cmd = rng.uniform(-0.6, 0.6, size=(n, 2))
    draws = pl.DataFrame([draw_disturbance(params.robust.disturbances, seed=seed, rollout_id=i).columns()
                          for i in range(n)], schema={c: pl.Float64 for c in DRAW_COLUMNS})
    payload = draws["payload_kg"].to_numpy()
    norms = 0.1 + 0.02 * np.log(q) ** 2 + 0.01 * payload[:, None] + 0.05 * np.abs(cmd[:, :1])
    norms = np.concatenate([norms, norms.sum(axis=1, keepdims=True)], axis=1)
    fell = (payload > 5.0) & (q[:, PZ] < 30.0)
    split = np.where(np.arange(n) % 5 == 0, "val", np.where(np.arange(n) % 5 == 1, "test", "train"))
    desired = np.zeros((n, 12))
    desired[:, STATE_NAMES.index("vx")], desired[:, STATE_NAMES.index("vy")] = cmd[:, 0], cmd[:, 1]
    return pl.DataFrame({"rollout_id": np.arange(n), "split": split, "fell": fell,
                         **dict(zip(Q_COLUMNS, q.T, strict=True)), **dict(zip(DESIRED_COLUMNS, desired.T, strict=True)),
                         **dict(zip(NORM_COLUMNS, norms.T, strict=True))}).hstack(draws)


def _tiny_train(params):
    return dataclasses.replace(params.train, hidden_layers=2, hidden_units=32, max_epochs=60, patience=60,
                               batch_size=32, threads=1, learning_rate=3e-3)


def test_fallen_rollouts_norms_do_not_train_the_norm_outputs_and_the_fall_head_learns_the_falls():
    frame = _synthetic_frame()
    cfg = _tiny_train(_params())
    model, _, metrics = train_robust(frame, cfg, fall_weight=1.0, nominal_friction=MU, log=lambda line: None)
    fell = frame["fell"]
    assert 40 < int(fell.sum()) < 200
    garbled = frame.with_columns(pl.when(fell).then(1e3).otherwise(pl.col(c)).alias(c) for c in NORM_COLUMNS)
    other, _, _ = train_robust(garbled, cfg, fall_weight=1.0, nominal_friction=MU, log=lambda line: None)
    for (name, a), b in zip(model.network.state_dict().items(), other.network.state_dict().values(), strict=True):
        assert torch.equal(a, b), name                   # a fallen rollout's norms change nothing
    assert metrics["test_fall"]["auc"] > 0.9
    assert metrics["test_r2_walked"]["e_composite"] > 0.5


def test_robust_model_file_round_trip_and_refusals(tmp_path):
    frame = _synthetic_frame(200)
    model, _, _ = train_robust(frame, dataclasses.replace(_tiny_train(_params()), max_epochs=2), fall_weight=1.0,
                               nominal_friction=MU, log=lambda line: None)
    model.save(tmp_path / "robust.npz")
    back = RobustSurrogate.load(tmp_path / "robust.npz")
    x = np.column_stack([frame.select(*Q_COLUMNS, "d_vx", "d_vy").to_numpy(), disturbance_features(frame, MU)])
    assert x.shape[1] == len(ROBUST_INPUTS)
    np.testing.assert_array_equal(back.predict(x), model.predict(x))
    p_fall = back.predict(x)[:, -1]
    assert ((p_fall >= 0) & (p_fall <= 1)).all()
    with pytest.raises(ModelFileError, match="trained on other columns"):
        Surrogate.load(tmp_path / "robust.npz")               # the nominal stages refuse the robust file


def test_disturbance_features_are_the_push_in_the_world_frame_and_the_feet_friction():
    draws = pl.DataFrame([{**dict.fromkeys(DRAW_COLUMNS, 0.0), "push_impulse_Ns": 10.0, "push_direction_deg": 90.0,
                           "push_time_s": 0.5},
                          {**dict.fromkeys(DRAW_COLUMNS, 0.0), "friction_coefficient": 0.4}])
    f = disturbance_features(draws, MU)
    np.testing.assert_allclose(f[0, 5:8], [0.0, 10.0, 0.5], atol=1e-12)
    assert f[0, 4] == MU and f[1, 4] == 0.4 and f[1, 7] == 0.0


def test_auc_and_grid_nodes():
    assert auc(np.array([0.9, 0.8, 0.1]), np.array([True, True, False])) == 1.0
    assert auc(np.array([0.5, 0.5]), np.array([True, False])) == 0.5
    assert auc(np.array([0.5]), np.array([True])) is None
    assert grid_nodes(_params()).height == 9
    assert build_network(22, 14, 1, 4)[-1].__class__.__name__ == "Sigmoid"


def test_robust_refine_simulates_around_the_tuned_q_under_draws_and_a_rerun_keeps_its_rounds(tmp_path):
    from quad.methods.robust_refine import proposals, round_jobs, run_robust_refine
    from quad.recording.mcap_log import list_rollouts
    from quad.store.rollout_jobs import RolloutMeta

    params = params_from_dict(tiny_raw())
    frame = _synthetic_frame(200)
    model, _, _ = train_robust(frame, dataclasses.replace(_tiny_train(params), max_epochs=2), fall_weight=1.0,
                               nominal_friction=MU, log=lambda line: None)
    table, _ = robust_tune(params, model, MU, log=lambda line: None)
    q = proposals(params, table.sort("ix", "iy"), 0)
    assert q.shape == (9, 2, 12)
    np.testing.assert_allclose(q[:, 0], table.sort("ix", "iy").select(Q_COLUMNS).to_numpy(), rtol=1e-12)
    assert not np.allclose(q[:, 1], q[:, 0])
    jobs = round_jobs(params, q, table.select("node_vx", "node_vy").to_numpy(), 0)
    assert len({j.disturbance for j in jobs}) > len(jobs) // 2 and all(j.duration_s == 0.3 for j in jobs)
    refined, _, metrics = run_robust_refine(params, frame, model, table, tmp_path, nominal_friction=MU,
                                            fingerprint_of="a", log=lambda line: None)
    assert metrics["rollouts_refinement"] == 18 and refined.height == 9
    recorded = {RolloutMeta.from_record(m).disturbance for shard in (tmp_path / "round-000").glob("shard-*.mcap")
                for m in list_rollouts(shard).values()}
    assert recorded == {j.disturbance for j in jobs}
    again, _, _ = run_robust_refine(params, frame, model, table, tmp_path, nominal_friction=MU, fingerprint_of="a",
                                    log=lambda line: None)
    assert again.equals(refined)


def test_a_nominal_dataset_is_refused_in_one_line():
    with pytest.raises(ValueError, match=r"no column 'payload_kg' \(a nominal dataset"):
        train_robust(_synthetic_frame(50).drop(*DRAW_COLUMNS), _tiny_train(_params()), fall_weight=1.0,
                     nominal_friction=MU)
