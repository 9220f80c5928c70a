"""Rollouts as MCAP: protobuf messages with their schemas embedded, many rollouts per file (a shard).

Per rollout ``ID`` (an integer) the shard holds, at the logging rate:

- ``/rollout/ID/step``: ``quad.RolloutStep`` (quad.recording.schema), the full per-step record;
- with ``foxglove=True`` (single runs; for collections a parameter, off by default because it
  doubles the size):
  ``/rollout/ID/tf``: ``foxglove.FrameTransforms``: world -> ``rID/base``, ``rID/base`` -> ``rID/FL`` ... feet;
  ``/rollout/ID/forces``: ``foxglove.SceneUpdate``: one arrow per stance foot, ground force on the robot
  (``ARROW_M_PER_N`` m per N), in the world frame;

and an MCAP metadata record ``rollout/ID`` with its parameters (id, Q by name, command, seed,
status, fell, params hash, stance controller, logging rate, ...). Log times are nanoseconds
since the rollout's start. Channels are per rollout, so reading one rollout touches only the
chunks that hold its messages.

Crash safety: a shard is written to ``NAME.<pid>.partial`` (a name only its writer uses) and
renamed to ``NAME`` by ``close()``; a file that is truncated or has a corrupted byte raises
:class:`RecordingError` naming it.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.ArrowPrimitive_pb2 import ArrowPrimitive
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from quad.config import LEG_NAMES
from quad.recording.schema import (
    ESTIMATE_NAMES,
    ESTIMATE_SHAPES,
    FIELD_DTYPES,
    FIELD_NAMES,
    SCALAR_FIELDS,
    STEP_SHAPES,
    VECTOR_FIELDS,
    estimate_step_class,
    rollout_step_class,
)
from quad.recording.schema import file_descriptor_set as _fds
from quad.store.io import InputFileError, check_replaceable, open_input_file, parse_json

ARROW_M_PER_N = 0.004
PARTIAL_SUFFIX = ".partial"


class RecordingError(RuntimeError):
    """A log that cannot be read as a whole (truncated, corrupt, or missing what was asked)."""


LoggedRollout = dataclasses.make_dataclass(
    "LoggedRollout", [*((name, np.ndarray) for name in FIELD_NAMES), ("meta", dict),
                      ("estimate", dict | None, dataclasses.field(default=None))], frozen=True)
LoggedRollout.__doc__ = """One rollout at its logging rate: K steps, one array per field of
quad.recording.schema.FIELDS, shaped (K, *shape); meta: the metadata record (strings decoded
from JSON); estimate: under the estimator, {name: (K, *shape)} of quad.recording.schema.ESTIMATE_FIELDS
but time_s, else None."""
LoggedRollout.__module__ = __name__
ARRAY_FIELDS = FIELD_NAMES
# RolloutResult attributes whose name differs from the logged field's (the rest share the name)
_RESULT_NAMES = {"mpc_solve_s": "mpc_solve_s_tick", "mpc_status": "mpc_status_tick"}


def partial_name(path: Path) -> Path:
    """The temporary name only this process writes: ``NAME.<pid>.partial``."""
    return path.with_name(f"{path.name}.{os.getpid()}{PARTIAL_SUFFIX}")


def from_result(result, *, every_ticks: int, meta: dict, timings: bool = True) -> LoggedRollout:
    """Subsample a RolloutResult at every ``every_ticks``-th tick (from tick 0).

    The metadata always records the ground-force controller and the logging rate, and
    ``load_estimated: true`` when the online load estimate ran. timings=False
    writes 0 for the measured MPC solve times (collections: the same rollout gives the same bytes).
    """
    meta = {"stance": result.stance, "every_ticks": every_ticks, **meta}
    if result.load_estimated:      # absent otherwise: a collection's metadata stays what it was
        meta["load_estimated"] = True
    idx = np.arange(0, len(result.time_s), every_ticks)
    arrays = {name: getattr(result, _RESULT_NAMES.get(name, name))[idx] for name in FIELD_NAMES if name != "command"}
    arrays["command"] = np.tile(result.command, (idx.size, 1))
    if not timings:
        arrays["mpc_solve_s"] = np.zeros_like(arrays["mpc_solve_s"])
    estimate = None
    if result.estimated_state is not None:   # absent otherwise: the metadata and channels stay what they were
        meta["estimated"] = True
        estimate = {name: getattr(result, name)[idx] for name in ESTIMATE_NAMES if name != "time_s"}
    return LoggedRollout(**arrays, meta=meta, estimate=estimate)


class ShardWriter:
    """Writes rollouts into one MCAP file; the final name appears only after :meth:`close`.

    Use as a context manager: on an exception the partial file is removed, and a file that
    already exists under the final name is never touched.
    """

    def __init__(self, path: str | Path, *, foxglove: bool = True, chunk_size: int = 1 << 20):
        self.path = Path(path)
        self.foxglove = foxglove
        if self.path.exists():
            raise FileExistsError(f"{self.path}: exists; a shard is never overwritten")
        self.partial = partial_name(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.partial, "wb")  # noqa: SIM115 (closed in close/abort)
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD,
                              enable_crcs=True, enable_data_crcs=True)
        self._writer.start(profile="", library="quad")
        self._schemas = {}
        self._ids: set[int] = set()

    def _schema(self, cls: type) -> int:
        name = cls.DESCRIPTOR.full_name
        if name not in self._schemas:
            self._schemas[name] = self._writer.register_schema(name=name, encoding="protobuf", data=_fds(cls))
        return self._schemas[name]

    def add(self, rollout_id: int, log: LoggedRollout) -> None:
        """Append one rollout (its messages and metadata)."""
        if rollout_id in self._ids:
            raise ValueError(f"{self.path}: rollout {rollout_id} written twice")
        self._ids.add(rollout_id)
        step_cls = rollout_step_class()
        kinds = (("step", step_cls), ("tf", FrameTransforms), ("forces", SceneUpdate))
        channels = {
            kind: self._writer.register_channel(topic=f"/rollout/{rollout_id}/{kind}", message_encoding="protobuf",
                                                schema_id=self._schema(cls))
            for kind, cls in kinds[:3 if self.foxglove else 1]}
        frame = f"r{rollout_id}"
        k_steps = log.time_s.size
        vectors = {name: getattr(log, name).reshape(k_steps, -1).tolist() for name in VECTOR_FIELDS}
        scalars = {name: getattr(log, name).tolist() for name in SCALAR_FIELDS}   # Python floats and strings
        times_ns = np.round(log.time_s * 1e9).astype(np.int64).tolist()
        for k in range(k_steps):
            t_ns = times_ns[k]
            step = step_cls(**{name: scalars[name][k] for name in SCALAR_FIELDS},
                            **{name: vectors[name][k] for name in VECTOR_FIELDS})
            self._writer.add_message(channels["step"], log_time=t_ns, publish_time=t_ns,
                                     data=step.SerializeToString())
            if not self.foxglove:
                continue
            self._writer.add_message(channels["tf"], log_time=t_ns, publish_time=t_ns,
                                     data=_transforms(log, k, frame, t_ns).SerializeToString())
            self._writer.add_message(channels["forces"], log_time=t_ns, publish_time=t_ns,
                                     data=_arrows(log, k, frame, t_ns).SerializeToString())
        if log.estimate is not None:
            self._add_estimate(rollout_id, log, times_ns)
        meta = {key: json.dumps(value) for key, value in log.meta.items()}
        meta["id"] = json.dumps(int(rollout_id))
        self._writer.add_metadata(name=f"rollout/{rollout_id}", data=meta)

    def _add_estimate(self, rollout_id: int, log: LoggedRollout, times_ns: list[int]) -> None:
        """The estimate channel of a rollout under the estimator (quad.EstimateStep at each logged step)."""
        cls = estimate_step_class()
        channel = self._writer.register_channel(topic=f"/rollout/{rollout_id}/estimate", message_encoding="protobuf",
                                                schema_id=self._schema(cls))
        vectors = {name: log.estimate[name].reshape(len(times_ns), -1).tolist() for name in ESTIMATE_NAMES
                   if name != "time_s"}
        times_s = log.time_s.tolist()
        for k, t_ns in enumerate(times_ns):
            step = cls(time_s=times_s[k], **{name: v[k] for name, v in vectors.items()})
            self._writer.add_message(channel, log_time=t_ns, publish_time=t_ns, data=step.SerializeToString())

    def add_failed(self, rollout_id: int, meta: dict) -> None:
        """Record a rollout that produced no usable steps (status ``error``): its metadata only."""
        if rollout_id in self._ids:
            raise ValueError(f"{self.path}: rollout {rollout_id} written twice")
        self._ids.add(rollout_id)
        record = {key: json.dumps(value) for key, value in meta.items()}
        record["id"] = json.dumps(int(rollout_id))
        self._writer.add_metadata(name=f"rollout/{rollout_id}", data=record)

    def close(self) -> Path:
        """Finish the file and give it its final name."""
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        check_replaceable(self.path)
        os.replace(self.partial, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial file."""
        if not self._file.closed:
            self._file.close()
        self.partial.unlink(missing_ok=True)

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _transforms(log: LoggedRollout, k: int, frame: str, t_ns: int) -> FrameTransforms:
    msg = FrameTransforms()
    base = msg.transforms.add(parent_frame_id="world", child_frame_id=f"{frame}/base")
    base.timestamp.FromNanoseconds(t_ns)
    base.translation.x, base.translation.y, base.translation.z = (float(v) for v in log.base_pos_W[k])
    w, x, y, z = (float(v) for v in log.base_quat_WB[k])
    base.rotation.w, base.rotation.x, base.rotation.y, base.rotation.z = w, x, y, z
    R = _rotation(log.base_quat_WB[k])
    for leg, name in enumerate(LEG_NAMES):
        foot = msg.transforms.add(parent_frame_id=f"{frame}/base", child_frame_id=f"{frame}/{name}")
        foot.timestamp.FromNanoseconds(t_ns)
        p_B = R.T @ (log.p_foot_W[k, leg] - log.base_pos_W[k])
        foot.translation.x, foot.translation.y, foot.translation.z = (float(v) for v in p_B)
        foot.rotation.w = 1.0
    return msg


def _arrows(log: LoggedRollout, k: int, frame: str, t_ns: int) -> SceneUpdate:
    msg = SceneUpdate()
    entity = msg.entities.add(frame_id="world", id=f"{frame}/ground_forces")
    entity.timestamp.FromNanoseconds(t_ns)
    for leg in range(4):
        f = log.forces_W[k, leg]
        norm = float(np.linalg.norm(f))
        if not log.contact[k, leg] or norm < 1e-9:
            continue
        arrow: ArrowPrimitive = entity.arrows.add(shaft_diameter=0.01, head_diameter=0.025, head_length=0.03)
        arrow.shaft_length = max(norm * ARROW_M_PER_N - 0.03, 0.0)
        position = arrow.pose.position
        position.x, position.y, position.z = (float(v) for v in log.p_foot_W[k, leg])
        qw, qx, qy, qz = _quat_x_to(f / norm)
        arrow.pose.orientation.w, arrow.pose.orientation.x = qw, qx
        arrow.pose.orientation.y, arrow.pose.orientation.z = qy, qz
        arrow.color.r, arrow.color.g, arrow.color.b, arrow.color.a = 0.9, 0.3, 0.1, 1.0
    return msg


def _rotation(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _quat_x_to(d: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) rotating +x onto the unit vector d."""
    axis = np.cross([1.0, 0.0, 0.0], d)
    s = np.linalg.norm(axis)
    c = float(d[0])
    if s < 1e-12:
        return (1.0, 0.0, 0.0, 0.0) if c > 0 else (0.0, 0.0, 0.0, 1.0)
    angle = np.arctan2(s, c)
    axis = axis / s * np.sin(angle / 2)
    return float(np.cos(angle / 2)), float(axis[0]), float(axis[1]), float(axis[2])


# ----------------------------------------------------------------------------- reading


MAX_LOG_BYTES = 1 << 36
"""The largest log or shard read (64 GiB): far beyond any log or shard this project writes."""


def _open(path: Path):
    """The open file and MCAP reader of a complete log; RecordingError (one line) otherwise."""
    if not path.exists() and not path.is_symlink():
        partials = sorted(path.parent.glob(f"{path.name}.*{PARTIAL_SUFFIX}"))
        hint = f" (an unfinished {partials[0].name} exists: the writer did not finish)" if partials else ""
        raise RecordingError(f"{path}: no such log{hint}")
    try:
        f = open_input_file(path, what="MCAP log", max_bytes=MAX_LOG_BYTES)
    except InputFileError as exc:  # a folder, a FIFO, a device, a dangling symlink: never opened
        raise RecordingError(str(exc)) from None
    try:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
    except (McapError, EOFError, ValueError, OSError) as exc:
        f.close()
        raise RecordingError(f"{path}: not a complete MCAP file ({type(exc).__name__}: {exc})") from None
    if summary is None:
        f.close()
        raise RecordingError(f"{path}: not a complete MCAP file (no summary section: truncated?)")
    return f, reader


def list_rollouts(path: str | Path) -> dict[int, dict]:
    """Metadata of every rollout in a shard, by id."""
    path = Path(path)
    f, reader = _open(path)
    with f:
        try:
            out = {}
            for record in reader.iter_metadata():
                if record.name.startswith("rollout/"):
                    meta = {k: parse_json(v) for k, v in record.metadata.items()}
                    out[int(meta["id"])] = meta
            return out
        except (McapError, EOFError, ValueError, OSError) as exc:
            raise RecordingError(f"{path}: corrupt metadata ({type(exc).__name__}: {exc})") from None


def read_rollout(path: str | Path, rollout_id: int) -> LoggedRollout:
    """One rollout's steps, decoding only its own channel's chunks."""
    path = Path(path)
    metas = list_rollouts(path)
    if rollout_id not in metas:
        raise RecordingError(f"{path}: no rollout {rollout_id} (has {sorted(metas)[:10]}...)")
    step_cls, estimate_cls = rollout_step_class(), estimate_step_class()
    rows: dict[str, list] = {name: [] for name in ARRAY_FIELDS}
    estimate_rows: dict[str, list] = {name: [] for name in ESTIMATE_NAMES if name != "time_s"}
    topics = [f"/rollout/{rollout_id}/step", f"/rollout/{rollout_id}/estimate"]
    f, reader = _open(path)
    with f:
        try:
            for _schema, channel, message in reader.iter_messages(topics=topics, log_time_order=False):
                if channel.topic == topics[1]:
                    step = estimate_cls.FromString(message.data)
                    for name in estimate_rows:
                        estimate_rows[name].append(list(getattr(step, name)))
                    continue
                step = step_cls.FromString(message.data)
                for name in ARRAY_FIELDS:
                    rows[name].append(getattr(step, name))
        except (McapError, EOFError, ValueError, OSError) as exc:
            raise RecordingError(
                f"{path}: corrupt data in rollout {rollout_id} ({type(exc).__name__}: {exc})") from None
        except Exception as exc:  # protobuf's DecodeError
            raise RecordingError(f"{path}: undecodable message in rollout {rollout_id} ({exc})") from None
    k = len(rows["time_s"])
    if k == 0:
        raise RecordingError(f"{path}: rollout {rollout_id} has no steps")
    arrays = {}
    for name in ARRAY_FIELDS:
        dtype, shape = FIELD_DTYPES[name], STEP_SHAPES[name]
        values = [list(v) for v in rows[name]] if shape else rows[name]
        arrays[name] = np.array(values, dtype=dtype).reshape((k, *shape))
    estimate = None
    if metas[rollout_id].get("estimated", False):
        if any(len(v) != k for v in estimate_rows.values()):
            raise RecordingError(f"{path}: rollout {rollout_id}'s estimate channel has "
                                 f"{len(next(iter(estimate_rows.values())))} steps, its steps {k}")
        estimate = {name: np.array(v, dtype=float).reshape((k, *ESTIMATE_SHAPES[name])) for name, v in
                    estimate_rows.items()}
    return LoggedRollout(**arrays, meta=metas[rollout_id], estimate=estimate)



def read_shard(path: str | Path, fields: tuple[str, ...] = ("time_s", "state", "reference")
               ) -> tuple[dict[int, dict], dict[int, dict[str, np.ndarray]]]:
    """Every rollout of a shard in one pass: (metadata by id, {id: {field: array}}).

    fields: names of per-step fields (``time_s``, ``mpc_solve_s`` scalars (K,); vectors as in
    :class:`LoggedRollout`, e.g. ``state`` (K, 12)). Rollouts without steps (status ``error``)
    appear only in the metadata.
    """
    path = Path(path)
    metas = list_rollouts(path)
    step_cls = rollout_step_class()
    rows: dict[int, dict[str, list]] = {}
    f, reader = _open(path)
    with f:
        try:
            # file order (each rollout's steps as they were written): no global time sort, 5x faster
            for _schema, channel, message in reader.iter_messages(log_time_order=False):
                parts = channel.topic.split("/")
                if len(parts) != 4 or parts[3] != "step":
                    continue
                step = step_cls.FromString(message.data)
                per = rows.setdefault(int(parts[2]), {name: [] for name in fields})
                for name in fields:
                    per[name].append(getattr(step, name))
        except (McapError, EOFError, ValueError, OSError) as exc:
            raise RecordingError(f"{path}: corrupt data ({type(exc).__name__}: {exc})") from None
        except Exception as exc:  # protobuf's DecodeError
            raise RecordingError(f"{path}: undecodable message ({exc})") from None
    unknown = sorted(set(rows) - set(metas))
    if unknown:
        raise RecordingError(f"{path}: steps of rollout {unknown[0]} without its metadata record")
    arrays = {}
    for rid, per in rows.items():
        arrays[rid] = {name: np.array([list(v) for v in values] if values and not np.isscalar(values[0])
                                      else values, dtype=float) for name, values in per.items()}
    return metas, arrays
