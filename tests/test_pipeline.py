"""Stages dataset, train, grid, optimise, validate: each against a plain reference or a known answer."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import polars as pl
import pytest
import torch
from tiny_config import REPO, tiny_raw

from quad.columns import DESIRED_COLUMNS, INPUT_COLUMNS, NORM_COLUMNS, Q_COLUMNS
from quad.compare.stats import reduction_pct
from quad.config import STATE_NAMES, ConfigError, params_from_dict, q_from_set
from quad.metrics import composite_norm, error_norms, held_norms
from quad.sim.rollout import rollout
from quad.store.q_table import QSchedule
from quad.study.collect import collect
from quad.study.dataset import build_dataset, split_labels
from quad.study.grid import best_per_node, nearest_node, node_axes
from quad.study.optimise import neighbour_pairs, optimise
from quad.study.train import train
from quad.study.validate import OPTIMISED, PAPER_FCNN, jobs_for, run_validation
from quad.surrogate.network import Surrogate


@pytest.fixture(scope="module")
def tiny():
    return params_from_dict(tiny_raw())


# ----------------------------------------------------------------------------- dataset


def test_held_norms_equal_norms_of_the_padded_trajectory():
    rng = np.random.default_rng(0)
    state, reference = rng.normal(size=(7, 12)), rng.normal(size=(7, 12))
    assert np.allclose(held_norms(state, reference, 7), error_norms(state, reference))
    padded_s = np.vstack([state, np.tile(state[-1], (5, 1))])
    padded_r = np.vstack([reference, np.tile(reference[-1], (5, 1))])
    assert np.allclose(held_norms(state, reference, 12), error_norms(padded_s, padded_r))
    with pytest.raises(ValueError, match="8 samples for a window of 7"):
        held_norms(np.zeros((8, 12)), np.zeros((8, 12)), 7)


def test_dataset_from_mcap_equals_norms_of_the_in_memory_rollouts(tmp_path, tiny):
    params = dataclasses.replace(tiny, collect=dataclasses.replace(tiny.collect, rollouts=4))
    collect(params, tmp_path / "r", log=lambda line: None)
    frame = build_dataset(params, tmp_path / "r", workers=1)
    index = pl.read_parquet(tmp_path / "r/index.parquet")
    for row, meta in zip(frame.iter_rows(named=True), index.iter_rows(named=True), strict=True):
        q = np.array([meta[c] for c in Q_COLUMNS])
        r = rollout(params=params, q_diag=q, command_xy=(meta["vx"], meta["vy"]),
                    duration_s=params.collect.duration_s, seed=meta["sim_seed"])
        norms = held_norms(r.mpc_state, r.mpc_reference, round(r.planned_duration_s / params.mpc.step_s))
        assert np.allclose([row[f"e_{n}"] for n in STATE_NAMES], norms, rtol=1e-6, atol=1e-9)
        assert row["e_composite"] == pytest.approx(composite_norm(norms), rel=1e-6)
        assert (row["d_vx"], row["d_vy"], row["d_pz"]) == (meta["vx"], meta["vy"], params.mpc.desired_height_m)
        assert [row[c] for c in Q_COLUMNS] == q.tolist()


def test_split_is_seeded_by_rollout_not_by_order():
    ids = np.arange(1000)
    labels = split_labels(ids, seed=3, val_fraction=0.1, test_fraction=0.2)
    assert labels.count("val") == 100 and labels.count("test") == 200
    shuffled = np.random.default_rng(1).permutation(ids)
    again = dict(zip(shuffled.tolist(), split_labels(shuffled, seed=3, val_fraction=0.1, test_fraction=0.2),
                     strict=True))
    assert [again[i] for i in ids.tolist()] == labels
    assert split_labels(ids, seed=4, val_fraction=0.1, test_fraction=0.2) != labels


def test_dataset_without_index_names_the_file(tmp_path, tiny):
    with pytest.raises(FileNotFoundError, match=r"index.parquet: no rollout index"):
        build_dataset(tiny, tmp_path)


# ----------------------------------------------------------------------------- train


def _true_norms(q: np.ndarray, vx: np.ndarray) -> np.ndarray:
    """The synthetic ground truth: norms (N, 12) lowest at log Q = 2, growing with |vx|."""
    return 1.0 + 0.1 * (np.log(q) - 2.0) ** 2 + 0.5 * np.abs(vx)[:, None]


def _true_composite(q: np.ndarray, vx: np.ndarray) -> np.ndarray:
    return np.array([composite_norm(r) for r in _true_norms(q, vx)])


def _synthetic_frame(n: int = 600, seed: int = 0) -> pl.DataFrame:
    """Norms that depend smoothly on log Q and the command (a known, learnable map)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(0.1, 100.0, size=(n, 12))
    vx, vy = rng.uniform(-0.7, 0.7, n), rng.uniform(-0.6, 0.6, n)
    desired = np.zeros((n, 12))
    desired[:, 5], desired[:, 9], desired[:, 10] = 0.27, vx, vy
    norms, composite = _true_norms(q, vx), _true_composite(q, vx)
    data = {**{c: q[:, j] for j, c in enumerate(Q_COLUMNS)}, **{c: desired[:, j] for j, c in
                                                             enumerate(DESIRED_COLUMNS)}}
    data.update({c: norms[:, j] for j, c in enumerate(NORM_COLUMNS[:12])})
    data["e_composite"] = composite
    split = split_labels(np.arange(n), seed=0, val_fraction=0.15, test_fraction=0.15)
    return pl.DataFrame({"rollout_id": np.arange(n), "split": split, "fell": np.zeros(n, bool), **data})


@pytest.fixture(scope="module")
def trained(tiny):
    cfg = dataclasses.replace(tiny.train, hidden_layers=2, hidden_units=32, max_epochs=60, patience=60,
                              batch_size=32, learning_rate=3e-3)
    return cfg, *train(_synthetic_frame(), cfg, log=lambda line: None)


def test_training_learns_and_is_deterministic(trained):
    cfg, model, history, metrics = trained
    assert history[-1]["train_loss"] < 0.5 * history[0]["train_loss"]
    assert metrics["test_r2"]["e_composite"] > 0.6  # an untrained network scores below 0
    model2, history2, _ = train(_synthetic_frame(), cfg, log=lambda line: None)
    assert history2 == history
    for a, b in zip(model.network.state_dict().values(), model2.network.state_dict().values(), strict=True):
        assert torch.equal(a, b)


def _plain_training(frame: pl.DataFrame, cfg, epochs: int) -> dict[str, torch.Tensor]:
    """The reference: per-tensor Adam and standardisation per minibatch, through Surrogate's forward."""
    from quad.surrogate.network import Normalisation, build_network, transform_inputs

    part = frame.filter(pl.col("split") == "train")
    x, y = part.select(INPUT_COLUMNS).to_numpy(), part.select(NORM_COLUMNS).to_numpy()
    torch.manual_seed(cfg.seed)
    network = build_network(24, 13, cfg.hidden_layers, cfg.hidden_units)
    model = Surrogate(network, Normalisation.fit(x, y), hidden_layers=cfg.hidden_layers,
                      hidden_units=cfg.hidden_units)
    xt = torch.as_tensor(transform_inputs(x), dtype=torch.float32)
    yt = torch.as_tensor(model.scale(y), dtype=torch.float32)
    optimiser = torch.optim.Adam(network.parameters(), lr=cfg.learning_rate, foreach=False)
    generator = torch.Generator().manual_seed(cfg.seed)
    for _ in range(epochs):
        network.train()
        order = torch.randperm(len(xt), generator=generator)
        for i in range(0, len(xt), cfg.batch_size):
            batch = order[i:i + cfg.batch_size]
            optimiser.zero_grad()
            loss = torch.nn.functional.mse_loss(model.scaled_from_log_q(xt[batch, :12], xt[batch, 12:]), yt[batch])
            loss.backward()
            optimiser.step()
    return network.state_dict()


def test_training_equals_the_plain_loop_bit_for_bit(tiny):
    """train's fast path (inputs standardised once, foreach Adam) gives the plain loop's weights."""
    cfg = dataclasses.replace(tiny.train, hidden_layers=2, hidden_units=32, max_epochs=5, patience=100,
                              batch_size=32, learning_rate=3e-3)
    frame = _synthetic_frame()
    model, _, metrics = train(frame, cfg, log=lambda line: None)
    reference = _plain_training(frame, cfg, epochs=metrics["best_epoch"])  # train keeps its best epoch
    for name, a in model.network.state_dict().items():
        assert torch.equal(a, reference[name]), name


def test_model_file_round_trips_without_pickle(tmp_path, trained):
    _, model, _, _ = trained
    model.save(tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz", allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)
    loaded = Surrogate.load(tmp_path / "m.npz")
    x = _synthetic_frame(20, seed=5).select(INPUT_COLUMNS).to_numpy()
    assert np.array_equal(loaded.predict(x), model.predict(x))
    (tmp_path / "bad.npz").write_bytes(b"not a model")
    with pytest.raises(ValueError, match=r"bad.npz: not a surrogate model file"):
        Surrogate.load(tmp_path / "bad.npz")


# ----------------------------------------------------------------------------- grid


def test_nearest_node_and_axes(tiny):
    vx_axis, vy_axis = node_axes(dataclasses.replace(tiny.grid, step_mps=0.1, vx_range_mps=(-0.7, 0.7),
                                                     vy_range_mps=(-0.6, 0.6)))
    assert (len(vx_axis), len(vy_axis)) == (15, 13) and vx_axis[7] == 0.0
    assert nearest_node(np.array([-0.9, -0.7, -0.649, 0.04, 0.06, 0.7, 3.0]), vx_axis).tolist() == [
        0, 0, 1, 7, 8, 14, 14]


def test_best_per_node_takes_the_lowest_standing_composite(tiny):
    frame = _synthetic_frame(200)
    frame = frame.with_columns(pl.Series("fell", np.arange(200) % 7 == 0))
    grid = best_per_node(frame, tiny.grid)
    vx_axis, vy_axis = node_axes(tiny.grid)
    assert grid.height == len(vx_axis) * len(vy_axis)
    standing = frame.filter(~pl.col("fell")).with_columns(
        pl.Series("ix", nearest_node(frame.filter(~pl.col("fell"))["d_vx"].to_numpy(), vx_axis)),
        pl.Series("iy", nearest_node(frame.filter(~pl.col("fell"))["d_vy"].to_numpy(), vy_axis)))
    for row in grid.iter_rows(named=True):
        at = standing.filter((pl.col("ix") == row["ix"]) & (pl.col("iy") == row["iy"]))
        assert row["n_rollouts"] == at.height
        if at.height:
            assert row["best_e_composite"] == at["e_composite"].min()
            assert row["best_rollout_id"] == at.sort("e_composite")["rollout_id"][0]
        else:
            assert row["best_e_composite"] is None


# ----------------------------------------------------------------------------- optimise


@pytest.mark.parametrize("objective", ["composite", "match_best"])
def test_optimise_improves_its_objective_inside_the_range(tiny, trained, objective):
    _, model, _, _ = trained
    grid = best_per_node(_synthetic_frame(400), tiny.grid)
    cfg = dataclasses.replace(tiny.optimise, objective=objective, iterations=150, learning_rate=0.05,
                              q_range=(0.5, 50.0))
    table, m = optimise(tiny, grid, model, cfg, log=lambda line: None)
    q = table.select(Q_COLUMNS).to_numpy()
    assert ((q >= 0.5) & (q <= 50.0)).all()
    if objective == "composite":
        assert m["pred_composite_optimised_mean"] < m["pred_composite_initial_mean"]
        # and the true (synthetic) composite at the optimised Q is lower than at the initial Q
        q0 = np.array(q_from_set(tiny, cfg.initial_q_set))
        vx = table["node_vx"].to_numpy()
        assert _true_composite(q, vx).mean() < _true_composite(np.tile(q0, (len(vx), 1)), vx).mean()
    else:
        start = dataclasses.replace(cfg, iterations=1)
        assert m["final_fit_loss"] < optimise(tiny, grid, model, start, log=lambda line: None)[1]["final_fit_loss"]


def test_neighbour_pairs_of_a_grid():
    ix, iy = np.repeat(np.arange(3), 2), np.tile(np.arange(2), 3)
    pairs = {tuple(sorted(p)) for p in neighbour_pairs(ix, iy).tolist()}
    assert len(pairs) == 2 * 2 + 3 * 1  # 3 x 2 grid: 4 horizontal + 3 vertical edges
    assert all(abs(ix[a] - ix[b]) + abs(iy[a] - iy[b]) == 1 for a, b in pairs)


def _schedule_table() -> pl.DataFrame:
    rows = []
    for i, vx in enumerate((0.0, 0.5)):
        for j, vy in enumerate((-0.2, 0.2)):
            rows.append({"node_vx": vx, "node_vy": vy, **{c: 10.0 ** (i + 2 * j) * (k + 1)
                                                          for k, c in enumerate(Q_COLUMNS)}})
    return pl.DataFrame(rows)


def test_q_schedule_interpolates_log_q_and_clamps(tmp_path):
    table = _schedule_table()
    schedule = QSchedule(table)
    for row in table.iter_rows(named=True):
        assert np.allclose(schedule(np.array([row["node_vx"], row["node_vy"]])), [row[c] for c in Q_COLUMNS])
    q = table.select(Q_COLUMNS).to_numpy()
    assert np.allclose(schedule(np.array([0.25, 0.0])), np.exp(np.log(q).mean(axis=0)))  # geometric mean
    assert np.allclose(schedule(np.array([9.0, -9.0])), q[2])  # outside: the nearest corner
    table.write_parquet(tmp_path / "s.parquet")
    assert np.allclose(QSchedule.load(tmp_path / "s.parquet")(np.array([0.1, 0.1])), schedule(np.array([0.1, 0.1])))
    with pytest.raises(ValueError, match="do not form a 2 x 2 grid"):
        QSchedule(table.head(3))
    with pytest.raises(ValueError, match="finite and positive"):
        QSchedule(table.with_columns(pl.lit(0.0).alias("q_roll")))


def test_q_schedule_follows_the_command_in_a_rollout(tiny):
    seen = []

    def schedule(command):
        seen.append(tuple(command))
        return np.array(q_from_set(tiny, "reference"))

    r = rollout(params=tiny, q_diag=np.array(q_from_set(tiny, "manual")), command_xy=(0.2, 0.0), duration_s=0.3,
                q_schedule=schedule)
    assert len(seen) == len(r.mpc_time_s) and set(seen) == {(0.2, 0.0)}


# ----------------------------------------------------------------------------- validate


def test_validation_jobs_and_reduction(tiny):
    table = _schedule_table()
    jobs = jobs_for(tiny, table)
    grid_jobs = [j for j in jobs if not j.label("paper_node")]
    seeds = tiny.validate.seeds
    assert len(grid_jobs) == 4 * (1 + len(tiny.validate.baselines)) * seeds
    assert {j.method for j in jobs if j.label("paper_node")} == {OPTIMISED, *tiny.validate.baselines, PAPER_FCNN}
    assert all(j.keep_result == (j.label("paper_node") and j.method != PAPER_FCNN and j.seed_index == 0) for j in jobs)
    assert sorted({j.seed_index for j in jobs}) == list(range(seeds))
    node = grid_jobs[0].command
    tuned = pl.DataFrame([{"node_vx": node[0], "node_vy": node[1], "tuner": "cmaes",
                           **{c: 1.0 for c in Q_COLUMNS}, "best_composite_seen": 1.0, "rollouts_used": 4}])
    extra = [j for j in jobs_for(tiny, table, tuned) if j.method == "cmaes"]
    assert len(extra) == seeds and {j.command for j in extra} == {node} and extra[0].q == (1.0,) * 12
    assert reduction_pct(5.71, 4.91) == pytest.approx(14.0, abs=0.1)
    assert reduction_pct(4.03, 2.22) == pytest.approx(45.0, abs=0.1)
    assert reduction_pct(2.0, 3.0) < 0


# ----------------------------------------------------------------------------- config and stage errors


def test_bad_pipeline_config_names_the_field():
    for section, field, value, match in (("grid", "step_mps", 0.25, "grid.vx_range_mps"),
                                         ("validate", "baselines", ["nope"], "validate.baselines"),
                                         ("optimise", "objective", "fastest", "optimise.objective"),
                                         ("dataset", "val_fraction", 0.6, "dataset.val_fraction"),
                                         ("train", "hidden_layers", 0, "train.hidden_layers")):
        raw = tiny_raw()
        raw[section][field] = value
        if section == "dataset":
            raw["dataset"]["test_fraction"] = 0.5
        with pytest.raises(ConfigError, match=match):
            params_from_dict(raw)


def test_stage_with_a_missing_input_says_which_and_keeps_outputs(tmp_path):
    metrics = tmp_path / "train.json"
    metrics.write_text("previous")
    done = subprocess.run([sys.executable, str(REPO / "stages/train.py"), str(REPO / "params.yaml"),
                           str(tmp_path / "missing.parquet"), str(tmp_path / "m.npz"), str(tmp_path / "e"),
                           str(metrics), str(tmp_path / "loss.csv")], capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.startswith("train: ") and "missing.parquet" in done.stderr
    assert "Traceback" not in done.stderr and metrics.read_text() == "previous"
    done = subprocess.run([sys.executable, str(REPO / "stages/grid.py"), "params.yaml"], capture_output=True,
                          text=True)
    assert done.returncode == 2 and "expected 4 arguments, got 1" in done.stderr


class _OnesModel:
    def predict(self, inputs: np.ndarray) -> np.ndarray:
        return np.ones((len(inputs), 13))


@pytest.fixture(scope="module")
def validated_one_worker(tiny):
    """(params with 3 seeds and no paper nodes, the optimised table, run_validation's table with 1 worker)."""
    manual = q_from_set(tiny, "manual")
    table = pl.DataFrame([{"node_vx": vx, "node_vy": vy, **dict(zip(Q_COLUMNS, manual, strict=True))}
                          for vx in (0.0, 0.6) for vy in (0.0,)])
    p1 = dataclasses.replace(tiny, validate=dataclasses.replace(tiny.validate, paper_nodes_vx_mps=(),
                                                                paper_nodes_vy_mps=(), seeds=3))
    return p1, table, run_validation(p1, table, _OnesModel(), log=lambda line: None)[0]


def test_validation_seeds_spread_and_same_tables_and_cis_with_one_and_two_workers(validated_one_worker):
    from quad.study.validate import metrics

    p1, table, a = validated_one_worker
    p2 = dataclasses.replace(p1, validate=dataclasses.replace(p1.validate, workers=2))
    b, _ = run_validation(p2, table, _OnesModel(), log=lambda line: None)
    assert a.equals(b) and metrics(p1, a) == metrics(p2, b)
    at = a.filter((pl.col("method") == "manual") & (pl.col("node_vx") == 0.6))["e_composite"].to_numpy()
    assert len(at) == 3 and len(np.unique(at)) == 3                # the seeds differ in their initial condition
    still = dataclasses.replace(p1, validate=dataclasses.replace(p1.validate, initial_joint_noise_rad=0.0))
    c, _ = run_validation(still, table.head(1), _OnesModel(), log=lambda line: None)
    assert c.filter(pl.col("method") == "manual")["e_composite"].n_unique() == 1


def test_validation_on_ray_gives_the_local_table_and_cis(validated_one_worker):
    pytest.importorskip("ray")
    from quad.study.validate import grid_reduction, metrics

    p1, table, a = validated_one_worker
    on_ray = dataclasses.replace(p1, collect=dataclasses.replace(p1.collect, executor="ray"),
                                 validate=dataclasses.replace(p1.validate, workers=2))
    b, _ = run_validation(on_ray, table, _OnesModel(), log=lambda line: None)
    assert a.equals(b) and metrics(p1, a) == metrics(on_ray, b)
    assert grid_reduction(a, OPTIMISED, "manual") == grid_reduction(b, OPTIMISED, "manual")
