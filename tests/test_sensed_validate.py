"""Stage sensed_validate (quad.methods.sensed_validate) at a tiny size: its runs are paired across
truth and the estimator, its report and metrics say what they must, and bad params name the field."""

import numpy as np
import polars as pl
import pytest
from tiny_config import tiny_raw

from quad.columns import Q_COLUMNS
from quad.config import ConfigError, params_from_dict, q_from_set
from quad.methods import sensed_validate as sv
from quad.store.load_q_table import LoadQSchedule
from quad.store.q_table import NODE_COLUMNS, QSchedule


def _rows(params, scale: float = 1.0) -> list[dict]:
    q = np.array(q_from_set(params, "reference")) * scale
    return [{NODE_COLUMNS[0]: vx, NODE_COLUMNS[1]: vy, **dict(zip(Q_COLUMNS, q * (1.0 + 0.1 * i), strict=True))}
            for i, (vx, vy) in enumerate((x, y) for x in (-0.6, 0.0, 0.6) for y in (-0.6, 0.0, 0.6))]


def _schedule(params) -> QSchedule:
    """A schedule of the reference Q scaled per node (a stand-in for robust_offset's table)."""
    return QSchedule(pl.DataFrame(_rows(params)))


def _load_schedule(params) -> LoadQSchedule:
    """The same over load: 0 and 5 kg (a stand-in for adaptive_tune's table)."""
    rows = [{**r, "load_kg": kg} for kg, scale in ((0.0, 1.0), (5.0, 1.5)) for r in _rows(params, scale)]
    return LoadQSchedule(pl.DataFrame(rows))


@pytest.fixture(scope="module")
def tiny():
    return params_from_dict(tiny_raw())


@pytest.fixture(scope="module")
def runs(tiny):
    return sv.run_sensed_validate(tiny, _schedule(tiny), _load_schedule(tiny), log=lambda line: None)


def test_every_rollout_is_paired_across_truth_and_the_estimator(tiny, runs):
    paired = runs.filter(pl.col("condition").str.starts_with(sv.LATENCY).not_())
    keys = ["condition", "vx", "vy", "method", "seed_index"]
    truth = paired.filter(pl.col("estimation") == sv.TRUTH).select(keys).sort(keys)
    est = paired.filter(pl.col("estimation") == sv.ESTIMATOR).select(keys).sort(keys)
    assert truth.height > 0 and truth.equals(est)
    assert runs.filter(pl.col("estimation") == sv.TRUTH)["est_v_rms"].null_count() == truth.height
    under = runs.filter(pl.col("estimation") == sv.ESTIMATOR)
    assert under["est_v_rms"].null_count() == 0 and (under["est_v_rms"] > 0).all()
    sweep = runs.filter(pl.col("condition").str.starts_with(sv.LATENCY))
    assert sorted(set(sweep["latency_ms"].to_list())) == list(tiny.sensed.validate.latency_ms)


def test_the_truth_half_is_the_study_as_it_was(tiny, runs):
    """A truth row is the rollout the study would make (same seed, same params but estimation.mode)."""
    from quad.compare.paired_runs import run_all, table
    from quad.parallel import executor_spec

    every = sv.runs_for(tiny, _schedule(tiny), _load_schedule(tiny))
    first = next(r for r in every if dict(r.labels)["estimation"] == sv.TRUTH)
    assert first.params.estimation.mode == "truth"
    again = table(run_all([first], executor_spec(tiny.collect, 1), log=lambda line: None))
    row = runs.filter(pl.col("estimation") == sv.TRUTH).row(0, named=True)
    assert again.row(0, named=True)["e_composite"] == row["e_composite"]


def test_the_report_and_metrics_say_the_verdict_and_the_sweep(tiny, runs):
    m = sv.summary(tiny, runs)
    overall = sv.verdict(tiny, m)
    text = sv.report(tiny, m, overall)
    assert "## Verdict" in text and "## Latency sweep" in text and "nominal" in text
    assert set(overall["first_fall_latency_ms"]) == {sv.ROBUST_OFFSET, sv.ADAPTIVE, *tiny.sensed.validate.baselines}
    nominal = m["conditions"]["nominal"]
    assert nominal["runs"][sv.ROBUST_OFFSET] == tiny.sensed.validate.seeds * len(tiny.robust.validate.commands_vx_mps)
    at = runs.filter((pl.col("condition") == "nominal") & (pl.col("method") == "manual")).sort("seed_index")
    truth = at.filter(pl.col("estimation") == sv.TRUTH)["e_composite"].to_numpy()
    est = at.filter(pl.col("estimation") == sv.ESTIMATOR)["e_composite"].to_numpy()
    assert nominal["estimation_cost_pct"]["manual"][0] == pytest.approx(np.mean(100 * (est - truth) / truth))
    plot = sv.latency_plot(m)
    assert plot.columns == ["latency_ms", "method", "falls", "rollouts", "composite"]


@pytest.mark.parametrize(("edit", "needle"), [
    (lambda v: v.update(baselines=["nosuch"]), "sensed.validate.baselines"),
    (lambda v: v.update(baselines=["manual", "manual"]), "names a Q set twice"),
    (lambda v: v.update(latency_ms=[0.0, 171.0]), "sensed.validate.latency_ms"),      # the field's bound
    (lambda v: v.update(seeds=0), "sensed.validate.seeds"),
])
def test_bad_sensed_params_name_the_field(edit, needle):
    raw = tiny_raw()
    edit(raw["sensed"]["validate"])
    with pytest.raises(ConfigError, match=needle):
        params_from_dict(raw)


def test_a_sweep_latency_must_leave_the_mpc_a_plan():
    raw = tiny_raw()
    raw["mpc"]["horizon_steps"] = 5                         # a 117 ms horizon: 60 ms each way is too long
    raw["sensed"]["validate"]["latency_ms"] = [0.0, 60.0]
    with pytest.raises(ConfigError, match=r"sensed\.validate\.latency_ms: 60\.0 ms each way is not shorter than half"):
        params_from_dict(raw)
