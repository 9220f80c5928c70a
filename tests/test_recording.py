import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from quad.config import q_from_set
from quad.metrics import error_norms
from quad.recording.mcap_log import (
    PARTIAL_SUFFIX,
    RecordingError,
    ShardWriter,
    from_result,
    list_rollouts,
    read_rollout,
)
from quad.recording.schema import SINGLE_PRECISION, rollout_step_class
from quad.sim.rollout import rollout


@pytest.fixture(scope="module")
def result(params):
    return rollout(params=params, q_diag=np.array(q_from_set(params, "reference")), command_xy=(0.4, -0.2),
                   duration_s=0.5)


def _meta(params):
    return {"q": q_from_set(params, "reference"), "command": [0.4, -0.2], "seed": 3, "status": "ok"}


def _shard(tmp_path, params, result, n=3, every=13, chunk_size=1 << 20, foxglove=True):
    path = tmp_path / "shard.mcap"
    with ShardWriter(path, chunk_size=chunk_size, foxglove=foxglove) as writer:
        for i in range(n):
            writer.add(10 + i, from_result(result, every_ticks=every, meta=_meta(params)))
    return path


def test_round_trip_is_exact_and_norms_agree(tmp_path, params, result):
    path = _shard(tmp_path, params, result)
    assert sorted(list_rollouts(path)) == [10, 11, 12]
    log = read_rollout(path, 11)
    np.testing.assert_array_equal(log.state, result.mpc_state)
    np.testing.assert_array_equal(log.reference, result.mpc_reference)
    idx = np.arange(0, len(result.time_s), 13)
    np.testing.assert_array_equal(log.contact, result.contact[idx])
    for name in SINGLE_PRECISION:  # stored as float32 (documented in the schema): exact after that rounding
        expected = getattr(result, name)[idx].astype(np.float32).astype(float)
        np.testing.assert_array_equal(getattr(log, name), expected, err_msg=name)
    np.testing.assert_array_equal(log.time_s, result.time_s[idx])
    assert list(log.mpc_status) == list(result.mpc_status_tick[idx])
    np.testing.assert_array_equal(error_norms(log.state, log.reference),
                                  error_norms(result.mpc_state, result.mpc_reference))
    assert log.meta["seed"] == 3 and log.meta["id"] == 11 and log.meta["q"] == q_from_set(params, "reference")
    assert log.meta["stance"] == params.control.stance and log.meta["every_ticks"] == 13


def test_schemas_are_embedded_and_self_describing(tmp_path, params, result):
    path = _shard(tmp_path, params, result, n=1)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    names = {s.name: s for s in summary.schemas.values()}
    assert {"quad.RolloutStep", "foxglove.FrameTransforms", "foxglove.SceneUpdate"} <= set(names)
    for name, schema in names.items():  # decodable from the file alone, as a viewer would
        assert schema.encoding == "protobuf"
        pool = descriptor_pool.DescriptorPool()
        for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
            pool.Add(file)
        message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    topics = {c.topic: c for c in summary.channels.values()}
    assert {"/rollout/10/step", "/rollout/10/tf", "/rollout/10/forces"} <= set(topics)


def test_truncated_and_flipped_files_are_reported(tmp_path, params, result):
    path = _shard(tmp_path, params, result, chunk_size=4096)
    data = path.read_bytes()
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(RecordingError, match=r"truncated\.mcap"):
        read_rollout(truncated, 10)
    # A flipped byte inside the data of rollout 12 (the last one written): the others still read.
    flipped = tmp_path / "flipped.mcap"
    corrupt = bytearray(data)
    corrupt[int(len(data) * 0.75)] ^= 0xFF
    flipped.write_bytes(bytes(corrupt))
    errors = 0
    for rid in (10, 11, 12):
        try:
            read_rollout(flipped, rid)
        except RecordingError as exc:
            assert "flipped.mcap" in str(exc)
            errors += 1
    assert errors >= 1
    read_rollout(flipped, 10)


def test_collection_shards_can_omit_the_foxglove_channels(tmp_path, params, result):
    path = _shard(tmp_path, params, result, n=2, foxglove=False)
    with open(path, "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert topics == {"/rollout/10/step", "/rollout/11/step"}
    np.testing.assert_array_equal(read_rollout(path, 11).state, result.mpc_state)


def test_missing_and_unknown(tmp_path, params, result):
    with pytest.raises(RecordingError, match="no such log"):
        read_rollout(tmp_path / "absent.mcap", 0)
    path = _shard(tmp_path, params, result, n=1)
    with pytest.raises(RecordingError, match="no rollout 99"):
        read_rollout(path, 99)
    with pytest.raises(FileExistsError, match="never overwritten"):
        ShardWriter(path)


def test_killed_writer_leaves_no_file_under_the_final_name(tmp_path):
    target = tmp_path / "killed.mcap"
    script = textwrap.dedent(f"""
        import time, numpy as np
        from quad.config import load_params, q_from_set
        from quad.recording.mcap_log import ShardWriter, from_result
        from quad.sim.rollout import rollout
        p = load_params({str(os.path.join(os.path.dirname(__file__), '..', 'params.yaml'))!r})
        r = rollout(params=p, q_diag=np.array(q_from_set(p, 'reference')), command_xy=(0, 0), duration_s=0.3)
        with ShardWriter({str(target)!r}) as w:
            for i in range(100000):
                w.add(i, from_result(r, every_ticks=1, meta={{}}))
                if i == 2:
                    print('writing', flush=True)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not target.exists()
    partial = target.with_name(f"{target.name}.{proc.pid}{PARTIAL_SUFFIX}")   # a name only its writer uses
    assert partial.exists()
    with pytest.raises(RecordingError, match=r"unfinished .*\.partial"):
        read_rollout(target, 0)


def test_rrd_has_the_robot_and_the_plots(tmp_path, params, result):
    rerun = shutil.which("rerun") or os.path.join(os.path.dirname(sys.executable), "rerun")
    from quad.recording.rerun_log import write_rrd

    log = from_result(result, every_ticks=1, meta=_meta(params))
    rrd = write_rrd(log, tmp_path / "run.rrd", recording_id="quad-test-rollout")
    env = dict(os.environ, RERUN_ANALYTICS="0")
    verify = subprocess.run([rerun, "rrd", "verify", str(rrd)], capture_output=True, text=True, env=env)
    assert verify.returncode == 0, verify.stderr
    printed = subprocess.run([rerun, "rrd", "print", str(rrd)], capture_output=True, text=True, env=env).stdout
    for entity in ("world/robot/base", "world/robot/FL_calf", "world/feet", "world/ground_forces", "world/footholds",
                   "world/path/desired", "plots/state/roll/actual", "plots/error/vx", "plots/forces/FL/fz",
                   "plots/torque/RR_calf", "plots/mpc/solve_ms"):
        assert f"/{entity}" in printed or entity in printed, entity
    assert "quad-test-rollout" in printed


def test_rerun_mcap_import_decodes_transforms(tmp_path, params, result):
    rerun = shutil.which("rerun") or os.path.join(os.path.dirname(sys.executable), "rerun")
    path = _shard(tmp_path, params, result, n=1)
    out = tmp_path / "converted.rrd"
    env = dict(os.environ, RERUN_ANALYTICS="0")
    conv = subprocess.run([rerun, "mcap", "convert", str(path), "-o", str(out)], capture_output=True, text=True,
                          env=env)
    assert conv.returncode == 0, conv.stderr
    printed = subprocess.run([rerun, "rrd", "print", str(out)], capture_output=True, text=True, env=env).stdout
    tf_lines = [line for line in printed.splitlines() if "/rollout/10/tf" in line and "Transform3D" in line]
    assert tf_lines and "Transform3D:translation" in tf_lines[0] and "Transform3D:quaternion" in tf_lines[0]


def _quad(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quad.cli", *args], capture_output=True, text=True)


def test_cli_logs_views_and_refuses_to_overwrite(tmp_path):
    repo_params = os.path.join(os.path.dirname(__file__), "..", "params.yaml")
    mcap, rrd, rrd2 = tmp_path / "run.mcap", tmp_path / "run.rrd", tmp_path / "view.rrd"
    sim_args = ("sim", "--vx", "0.3", "--vy", "0", "--duration", "0.3", "--params", repo_params)
    sim = _quad(*sim_args, "--mcap", str(mcap), "--rrd", str(rrd))
    assert sim.returncode == 0, sim.stderr
    assert mcap.exists() and rrd.exists()
    meta = list_rollouts(mcap)[0]
    assert meta["stance"] == "wbic" and meta["every_ticks"] == 1 and len(meta["params_hash"]) == 64
    again = _quad(*sim_args, "--mcap", str(mcap))
    assert again.returncode == 2 and "exists" in again.stderr and "Traceback" not in again.stderr
    view = _quad("view", str(mcap), "--rrd", str(rrd2))
    assert view.returncode == 0 and rrd2.exists(), view.stderr
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(mcap.read_bytes()[:1000])
    bad = _quad("view", str(broken), "--rrd", str(tmp_path / "x.rrd"))
    assert bad.returncode == 2 and "broken.mcap" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "x.rrd").exists()


def test_per_step_fields_are_declared_once():
    """The protobuf message, LoggedRollout and the readers' shapes all come from schema.FIELDS."""
    import dataclasses

    from quad.recording.mcap_log import LoggedRollout
    from quad.recording.schema import FIELD_NAMES, FIELDS, STEP_SHAPES

    assert [f.name for f in dataclasses.fields(LoggedRollout)] == [*FIELD_NAMES, "meta", "estimate"]
    assert [f.name for f in rollout_step_class().DESCRIPTOR.fields] == list(FIELD_NAMES)
    assert len(FIELDS) == len(STEP_SHAPES)


def test_read_rollout_shapes_follow_the_schema(tmp_path, params, result):
    from quad.recording.schema import STEP_SHAPES

    path = tmp_path / "one.mcap"
    with ShardWriter(path, foxglove=False) as writer:
        writer.add(0, from_result(result, every_ticks=13, meta=_meta(params), timings=False))
    log = read_rollout(path, 0)
    k = log.time_s.shape[0]
    for name, shape in STEP_SHAPES.items():
        assert getattr(log, name).shape == (k, *shape), name
    assert not log.mpc_solve_s.any()          # timings=False: no measurement in the bytes
