"""The project's protobuf schema for one logged control step, built in code (no protoc step).

``quad.RolloutStep`` (package ``quad``, file ``quad/rollout_step.proto``); vectors are flat,
legs in LEG_NAMES order, states in the eq. 6 order. What the error norms are computed from
(time, state, reference, command) is stored in double precision, so norms recomputed from a
log equal those computed in memory; the rest in single precision (7 significant digits),
which halves a 45,000-rollout collection:

    double time_s = 1;                 seconds since the rollout started
    repeated double state = 2;         (12,) body state
    repeated double reference = 3;     (12,) its reference
    repeated float forces_W = 4;       (12,) ground forces on the robot in use, world frame, N
    repeated float forces_mpc_W = 5;   (12,) the MPC's forces
    repeated bool contact = 6;         (4,) planned stance
    repeated float q = 7;              (12,) joint positions, rad
    repeated float qd = 8;             (12,) joint velocities, rad/s
    repeated float tau_Nm = 9;         (12,) joint torques
    repeated float p_foot_W = 10;      (12,) foot centres
    repeated float foothold_W = 11;    (12,) planned touchdown points
    repeated double command = 12;      (2,) commanded (vx, vy), m/s
    double mpc_solve_s = 13;           wall time of the latest MPC build + solve (0 in collections:
                                       a measurement, kept out of their reproducible bytes)
    string mpc_status = 14;            OSQP status of the latest solve
    repeated float base_pos_W = 15;    (3,) trunk origin
    repeated float base_quat_WB = 16;  (4,) trunk orientation (w, x, y, z)
    float payload_kg = 17;             the payload the trunk carries (sim.disturbance), kg
    float load_estimate_kg = 18;       the online estimate of it (quad.sim.load_estimate); 0 where the
                                       estimate did not run (metadata ``load_estimated``)

A log written before fields 17 and 18 existed reads them as 0 (protobuf's default).

A rollout under ``estimation.mode: estimator`` also has a channel of ``quad.EstimateStep`` (file
``quad/estimate_step.proto``; metadata ``estimated: true``) at the same times: the controller's body
state from its estimate beside the true one, and the filter's base position and velocity beside the
true ones. A rollout under truth has neither that channel nor its schema, so its bytes are what they
were:

    double time_s = 1;
    repeated double estimated_state = 2;      (12,) the controller's body state (eq. 6 order)
    repeated float base_vel_W = 3;            (3,) the true base velocity, m/s
    repeated float estimate_base_pos_W = 4;   (3,) the filter's base position, m
    repeated float estimate_base_vel_W = 5;   (3,) the filter's base velocity, m/s
"""

from __future__ import annotations

import functools

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

_D, _F = descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE, descriptor_pb2.FieldDescriptorProto.TYPE_FLOAT
_B, _S = descriptor_pb2.FieldDescriptorProto.TYPE_BOOL, descriptor_pb2.FieldDescriptorProto.TYPE_STRING
# The one list of per-step fields: the protobuf message, LoggedRollout's arrays and the readers'
# shapes are all derived from it. name, protobuf type, shape of one step (() = a scalar field).
FIELDS: tuple[tuple[str, int, tuple[int, ...]], ...] = (
    ("time_s", _D, ()),
    ("state", _D, (12,)),
    ("reference", _D, (12,)),
    ("forces_W", _F, (4, 3)),
    ("forces_mpc_W", _F, (4, 3)),
    ("contact", _B, (4,)),
    ("q", _F, (12,)),
    ("qd", _F, (12,)),
    ("tau_Nm", _F, (12,)),
    ("p_foot_W", _F, (4, 3)),
    ("foothold_W", _F, (4, 3)),
    ("command", _D, (2,)),
    ("mpc_solve_s", _D, ()),
    ("mpc_status", _S, ()),
    ("base_pos_W", _F, (3,)),
    ("base_quat_WB", _F, (4,)),
    ("payload_kg", _F, ()),
    ("load_estimate_kg", _F, ()),
)
FIELD_NAMES = tuple(name for name, _, _ in FIELDS)
STEP_SHAPES = {name: shape for name, _, shape in FIELDS}
VECTOR_FIELDS = tuple(name for name, _, shape in FIELDS if shape)
SCALAR_FIELDS = tuple(name for name, _, shape in FIELDS if not shape)
FIELD_DTYPES = {name: (bool if kind == _B else str if kind == _S else float) for name, kind, _ in FIELDS}
SINGLE_PRECISION = tuple(name for name, kind, _ in FIELDS if kind == _F)
MESSAGE_NAME = "quad.RolloutStep"

ESTIMATE_FIELDS: tuple[tuple[str, int, tuple[int, ...]], ...] = (
    ("time_s", _D, ()),
    ("estimated_state", _D, (12,)),
    ("base_vel_W", _F, (3,)),
    ("estimate_base_pos_W", _F, (3,)),
    ("estimate_base_vel_W", _F, (3,)),
)
ESTIMATE_NAMES = tuple(name for name, _, _ in ESTIMATE_FIELDS)
ESTIMATE_SHAPES = {name: shape for name, _, shape in ESTIMATE_FIELDS}


def _message_class(file_name: str, message: str, fields) -> type:
    """A protobuf message class of package ``quad`` with ``fields`` ((name, type, shape) each), built in code."""
    file = descriptor_pb2.FileDescriptorProto(name=file_name, package="quad", syntax="proto3")
    msg = file.message_type.add(name=message)
    for number, (name, kind, shape) in enumerate(fields, start=1):
        label = (descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED if shape
                 else descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL)
        msg.field.add(name=name, number=number, type=kind, label=label)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(f"quad.{message}"))


@functools.lru_cache(maxsize=1)
def rollout_step_class() -> type:
    """The generated message class for quad.RolloutStep."""
    return _message_class("quad/rollout_step.proto", "RolloutStep", FIELDS)


@functools.lru_cache(maxsize=1)
def estimate_step_class() -> type:
    """The generated message class for quad.EstimateStep (rollouts under the estimator only)."""
    return _message_class("quad/estimate_step.proto", "EstimateStep", ESTIMATE_FIELDS)


def file_descriptor_set(message_class: type) -> bytes:
    """Serialized FileDescriptorSet of a message's file and everything it imports (MCAP's schema data)."""
    files: dict[str, descriptor_pb2.FileDescriptorProto] = {}

    def add(file_descriptor) -> None:
        if file_descriptor.name in files:
            return
        for dep in file_descriptor.dependencies:
            add(dep)
        proto = descriptor_pb2.FileDescriptorProto()
        file_descriptor.CopyToProto(proto)
        files[file_descriptor.name] = proto

    add(message_class.DESCRIPTOR.file)
    return descriptor_pb2.FileDescriptorSet(file=list(files.values())).SerializeToString()
