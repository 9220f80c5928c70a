"""The robust study's collection: disturbances drawn per rollout, recorded, deterministic, refused when bad."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import polars as pl
import pytest
import yaml
from tiny_config import REPO, tiny_raw

from quad.config import ConfigError, params_from_dict
from quad.recording.mcap_log import list_rollouts, read_shard
from quad.sim.disturbance_draw import DRAW_COLUMNS, DisturbanceDraw, draw_disturbance
from quad.store.rollout_jobs import RolloutJob, RolloutMeta, ShardTask, simulate_shard
from quad.study.collect import collect, collect_jobs
from quad.study.dataset import build_dataset


def _robust_params(**disturbances):
    raw = tiny_raw()
    for kind, fields in disturbances.items():
        raw["robust"]["disturbances"][kind].update(fields)
    return params_from_dict(raw)


def test_draw_is_per_seed_within_its_ranges_and_on_at_its_probability():
    dist = _robust_params().robust.disturbances
    draws = [draw_disturbance(dist, seed=3, rollout_id=i) for i in range(2000)]
    assert draws[17] == draw_disturbance(dist, seed=3, rollout_id=17)          # the same keys, the same draw
    assert draws[17] != draw_disturbance(dist, seed=4, rollout_id=17)
    payload = np.array([d.payload_kg for d in draws])
    friction = np.array([d.friction_coefficient for d in draws])
    push = np.array([d.push_impulse_Ns for d in draws])
    for on, p in ((payload > 0, dist.payload.probability), (friction > 0, dist.friction.probability),
                  (push > 0, dist.push.probability)):
        assert abs(on.mean() - p) < 4 * np.sqrt(p * (1 - p) / len(draws))
    assert payload.max() <= dist.payload.mass_kg[1] and friction[friction > 0].min() >= 0.3
    assert friction.max() <= 1.0 and push.max() <= 30.0
    offsets = np.array([d.payload_offset_B_m for d in draws if d.payload_kg > 0])
    assert (offsets >= dist.payload.offset_lo_B_m).all() and (offsets <= dist.payload.offset_hi_B_m).all()
    angles = np.array([d.push_direction_deg for d in draws if d.push_impulse_Ns > 0])
    assert angles.min() >= 0 and angles.max() < 360 and angles.std() > 80          # all around, not one way
    both = np.mean((payload > 0) & (push > 0))                                   # kinds drawn independently
    assert abs(both - dist.payload.probability * dist.push.probability) < 0.04


def test_kinds_off_and_on_by_probability():
    dist = _robust_params(payload={"probability": 0.0}, friction={"probability": 1.0},
                          push={"probability": 0.0}).robust.disturbances
    draws = [draw_disturbance(dist, seed=0, rollout_id=i) for i in range(50)]
    assert all(d.payload_kg == 0 and d.push_impulse_Ns == 0 and d.friction_coefficient > 0 for d in draws)
    fixed = _robust_params(payload={"probability": 1.0, "mass_kg": [5.0, 5.0]}).robust.disturbances
    assert {draw_disturbance(fixed, seed=0, rollout_id=i).payload_kg for i in range(10)} == {5.0}


@pytest.mark.parametrize(
    ("kind", "fields", "needle"),
    [
        ("payload", {"mass_kg": [8.0, 2.0]}, "robust.disturbances.payload.mass_kg: [8.0, 2.0] is inverted"),
        ("payload", {"mass_kg": [-1.0, 5.0]}, "robust.disturbances.payload.mass_kg[0]: -1.0 is outside [0.0, 50.0] kg"),
        ("friction", {"coefficient": [0.0, 1.0]}, "robust.disturbances.friction.coefficient[0]: 0.0 is outside"),
        ("push", {"time_s": [0.1, 5.0]}, "push.time_s: 5.0 s is not within a collected rollout (robust.collect"),
        ("payload", {"offset_lo_B_m": [0.2, 0.0, 0.0]}, "offset_lo_B_m: 0.2 exceeds offset_hi_B_m = 0.1 on the x axis"),
        ("payload", {"probability": 1.5}, "robust.disturbances.payload.probability: 1.5 is outside [0.0, 1.0]"),
    ],
)
def test_bad_distribution_names_the_field(kind, fields, needle):
    with pytest.raises(ConfigError) as err:
        _robust_params(**{kind: fields})
    assert needle in str(err.value)


def test_bad_distribution_stops_the_pipeline_in_one_line(tmp_path):
    raw = tiny_raw()
    raw["robust"]["disturbances"]["wind"] = {"probability": 0.5}                # an unknown kind
    bad = tmp_path / "params.yaml"
    bad.write_text(yaml.safe_dump(raw, sort_keys=False))
    proc = subprocess.run([sys.executable, str(REPO / "stages" / "check_params.py"), str(bad),
                           str(tmp_path / "stamp.txt")], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "Traceback" not in proc.stderr
    assert "robust.disturbances.wind: unknown key (allowed: payload, friction, push)" in proc.stderr
    assert not (tmp_path / "stamp.txt").exists()


def _collect_robust(out, workers: int):
    params = _robust_params(payload={"probability": 0.75}, push={"probability": 0.5})
    rp = params.robust_collection()
    rp = dataclasses.replace(rp, collect=dataclasses.replace(rp.collect, workers=workers))
    summary, _ = collect(rp, out, disturbances=params.robust.disturbances, log=lambda line: None)
    return rp, params.robust.disturbances, summary


@pytest.fixture(scope="module")
def robust_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("robust")
    one = _collect_robust(root / "w1", 1)
    _collect_robust(root / "w2", 2)
    return root, one


def test_one_and_two_workers_give_the_same_bytes(robust_runs):
    root, _ = robust_runs
    names = sorted(p.name for p in (root / "w1").iterdir())
    assert names == sorted(p.name for p in (root / "w2").iterdir()) and "index.parquet" in names
    for name in names:
        assert (root / "w1" / name).read_bytes() == (root / "w2" / name).read_bytes(), name


def test_draw_recorded_in_metadata_index_and_dataset(robust_runs):
    root, (rp, dist, summary) = robust_runs
    jobs = {j.rollout_id: j for j in collect_jobs(rp, dist)}
    assert summary.rollouts == len(jobs) == 8 and summary.error == 0
    recorded = {}
    for shard in sorted((root / "w1").glob("shard-*.mcap")):
        for rid, meta in list_rollouts(shard).items():
            assert set(meta["disturbance"]) == {f.name for f in dataclasses.fields(DisturbanceDraw)}
            recorded[rid] = RolloutMeta.from_record(meta).disturbance
    assert recorded == {rid: j.disturbance for rid, j in jobs.items()}
    assert any(d.payload_kg > 0 for d in recorded.values()) and any(d.payload_kg == 0 for d in recorded.values())
    index = pl.read_parquet(root / "w1" / "index.parquet")
    frame = build_dataset(rp, root / "w1", workers=1)
    for table in (index, frame):
        assert set(DRAW_COLUMNS) <= set(table.columns)
        for row in table.iter_rows(named=True):
            assert {c: row[c] for c in DRAW_COLUMNS} == jobs[row["rollout_id"]].disturbance.columns()
    assert frame["fell"].dtype == pl.Boolean


def test_nominal_collection_records_no_disturbance(tmp_path):
    params = params_from_dict(tiny_raw(rollouts=2, shard_size=2))
    collect(params, tmp_path / "out", log=lambda line: None)
    (meta,) = [m for m in list_rollouts(tmp_path / "out" / "shard-00000.mcap").values()][:1]
    assert "disturbance" not in meta
    assert not set(DRAW_COLUMNS) & set(pl.read_parquet(tmp_path / "out" / "index.parquet").columns)




def test_a_draw_is_what_the_rollout_feels(tmp_path):
    params = params_from_dict(tiny_raw())
    base = RolloutJob(0, (30.0,) * 12, 0.3, 0.0, 5, 0.3)
    runs = {}
    for name, draw in (("none", None), ("zero", DisturbanceDraw()),
                       ("heavy", DisturbanceDraw(payload_kg=10.0, payload_offset_B_m=(0.0, 0.0, 0.05)))):
        out = simulate_shard(ShardTask("s.mcap", (dataclasses.replace(base, disturbance=draw),), params, "fp"))
        (tmp_path / f"{name}.mcap").write_bytes(out.mcap)
        _, arrays = read_shard(tmp_path / f"{name}.mcap", fields=("state",))
        runs[name] = arrays[0]["state"]
    np.testing.assert_array_equal(runs["zero"], runs["none"])        # an all-off draw is the nominal rollout
    pz = 5                                                           # eq. 6 order: roll pitch yaw px py pz
    assert runs["heavy"][-1, pz] < runs["none"][-1, pz] - 0.005     # 10 kg sinks the trunk


def test_job_round_trips_its_draw_through_json():
    draw = DisturbanceDraw(payload_kg=2.5, payload_offset_B_m=(0.1, -0.02, 0.03), friction_coefficient=0.4,
                           push_impulse_Ns=12.0, push_time_s=0.7, push_duration_s=0.05, push_direction_deg=200.0)
    meta = RolloutMeta(1, (1.0,) * 12, 0.1, 0.0, 3, 0.5, draw, fingerprint="f", status="ok")
    back = RolloutMeta.from_record(json.loads(json.dumps(meta.to_record())))
    assert back == meta and back.job().disturbance == draw
    with pytest.raises(KeyError, match="exactly the fields"):
        DisturbanceDraw.from_record({"payload_kg": 1.0})
    with pytest.raises(ValueError, match="no negative mass"):
        DisturbanceDraw(payload_kg=-1.0)
