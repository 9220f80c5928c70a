"""The robust tuners: the same robust loss and draws for every tuner, each rollout recorded with its draw."""

from __future__ import annotations

import dataclasses

import polars as pl
import pytest
from tiny_config import tiny_raw

from quad.config import params_from_dict
from quad.methods.baselines import nodes_for
from quad.methods.robust_baselines import robust_loss, run_robust_baselines, tuner_draw, yardstick
from quad.recording.mcap_log import list_rollouts
from quad.store.rollout_jobs import RolloutMeta


def _params():
    raw = tiny_raw()
    raw["robust"]["baselines"].update(budget=2)
    raw["baselines"].update(batch=2, cmaes_population=4)
    return params_from_dict(raw)


def _robust_q(params, reference: float = 2.0) -> pl.DataFrame:
    return pl.DataFrame([{"node_vx": vx, "node_vy": vy, "manual_pred_e_composite": reference}
                         for vx, vy in nodes_for(params)])


def test_the_loss_counts_a_fall_at_its_cost_and_a_walk_against_the_yardstick():
    assert robust_loss(3.0, False, 2.0, 5.0) == 1.5
    assert robust_loss(3.0, True, 2.0, 5.0) == 5.0
    params = _params()
    assert yardstick(_robust_q(params, 2.5), nodes_for(params)) == [2.5] * len(nodes_for(params))
    with pytest.raises(ValueError, match=r"node \(9, 9\) is not a node of the robust Q table"):
        yardstick(_robust_q(params), [(9.0, 9.0)])


def test_every_tuner_meets_the_same_draw_at_the_same_evaluation_of_a_node():
    draw = tuner_draw(_params())
    assert draw(0, 1) == draw(0, 1)
    assert draw(0, 1) != draw(0, 2) and draw(0, 1) != draw(1, 1)


def test_tuner_rollouts_carry_their_draws_and_a_rerun_keeps_them(tmp_path):
    params = _params()
    tuned, curves = run_robust_baselines(params, _robust_q(params), tmp_path, log=lambda line: None)
    assert set(tuned["tuner"]) == {"random", "cmaes", "bo"} and (tuned["rollouts_used"] == 2).all()
    assert (tuned["best_composite_seen"] > 0).all()
    draw = tuner_draw(params)
    wanted = {draw(n, e) for n in range(len(nodes_for(params))) for e in range(2)}
    recorded = []
    for shard in sorted((tmp_path / "evaluations").glob("round-*/shard-*.mcap")):
        for meta in list_rollouts(shard).values():
            m = RolloutMeta.from_record(meta)
            assert m.duration_s == params.robust.collect.duration_s
            recorded.append(m.disturbance)
    assert len(recorded) == tuned["rollouts_used"].sum() and set(recorded) == wanted
    again, _ = run_robust_baselines(params, _robust_q(params), tmp_path, log=lambda line: None)
    assert again.equals(tuned)                                       # kept evaluations, replayed tuners
    other = dataclasses.replace(params, robust=dataclasses.replace(
        params.robust, tune=dataclasses.replace(params.robust.tune, fall_cost=50.0)))
    assert run_robust_baselines(other, _robust_q(params, 4.0), tmp_path / "x", log=lambda line: None)[0].height == \
        tuned.height
    assert curves.height == tuned["rollouts_used"].sum()
