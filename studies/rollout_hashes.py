"""Hashes of rollout bytes, to show that a speed change leaves every rollout as it was.

    .venv/bin/python studies/rollout_hashes.py [--rollouts 30] [--out FILE.json] [--against FILE.json]

Simulates, with params.yaml (and each case's change): the first --rollouts jobs of the collection
(quad.study.collect.collect_jobs: random Q and commands, WBIC) written to one MCAP shard as collect
writes them (fingerprint field fixed, so the code's own hash does not enter), and, as arrays,
J^T f rollouts, a 5 kg payload, a 30 N s push, low friction, the OSQP solver and a ramp profile.
It prints one sha256 per case (of every array of the RolloutResult but the wall times and the load
fields; of the shard's metadata and messages) and, with
--against, whether each equals the one in that file (exit 1 if any differs). Run it before a change
with --out, after it with --against.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import io
import json
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from quad.config import load_params, q_from_set
from quad.sim.disturbance import with_disturbance
from quad.sim.profile import ramp
from quad.sim.rollout import rollout
from quad.store.rollout_jobs import ShardTask, simulate_shard
from quad.study.collect import collect_jobs

TIMING_FIELDS = ("wall_s", "mpc_solve_s", "mpc_solve_s_tick")
LOAD_FIELDS = ("payload_kg", "load_estimate_kg", "load_estimated", "mpc_mass_kg")
"""Fields the load adaptation added (6e61c17): left out, so that a digest compares with the references made
before them (they are a record of the rollout, not a change of it: the payload was already applied)."""
COMMANDS = ((0.5, 0.3), (0.7, 0.0), (0.0, -0.6), (-0.35, 0.3), (0.0, 0.0))


OPTIONAL_FIELDS = ("estimated_state", "base_vel_W", "estimate_base_pos_W", "estimate_base_vel_W")
"""RolloutResult fields set only under estimation.mode: estimator."""


def result_digest(results) -> str:
    """sha256 of every field of each RolloutResult but its wall times, in order; fields that are None
    (the estimator's, under truth) are left out, so that a digest compares with one made before they
    existed."""
    h = hashlib.sha256()
    for r in results:
        for f in dataclasses.fields(r):
            if f.name in TIMING_FIELDS or f.name in LOAD_FIELDS:
                continue
            value = getattr(r, f.name)
            if value is None and f.name in OPTIONAL_FIELDS:
                continue
            h.update(f.name.encode())
            h.update(np.ascontiguousarray(value).tobytes() if isinstance(value, np.ndarray) else repr(value).encode())
    return h.hexdigest()


def shard_digest(mcap: bytes) -> str:
    """sha256 of a shard's metadata records and messages, in file order: what a rollout wrote. The
    schema records are left out (the schema gains fields, 17 and 18 in 6e61c17, that a collection
    leaves at protobuf's default and so never writes)."""
    h = hashlib.sha256()
    reader = make_reader(io.BytesIO(mcap))
    for record in reader.iter_metadata():
        h.update(record.name.encode())
        h.update(repr(sorted(record.metadata.items())).encode())
    for _schema, channel, message in reader.iter_messages(log_time_order=False):
        h.update(channel.topic.encode())
        h.update(message.data)
    return h.hexdigest()


def cases(params, n_collect: int) -> dict[str, object]:
    """Name -> a function returning the bytes' digest of that case."""
    q = q_from_set(params, "reference")

    def arrays(p, **kw):
        return lambda: result_digest([rollout(params=p, q_diag=q, command_xy=c, duration_s=2.0, seed=3, **kw)
                                      for c in COMMANDS])

    def shard():
        jobs = tuple(collect_jobs(dataclasses.replace(params, collect=dataclasses.replace(
            params.collect, rollouts=n_collect))))
        out = simulate_shard(ShardTask("shard-00000.mcap", jobs, params, fingerprint="fixed"))
        return shard_digest(out.mcap)

    jtf = dataclasses.replace(params, control=dataclasses.replace(params.control, stance="jtf"))
    osqp = dataclasses.replace(params, mpc=dataclasses.replace(params.mpc, qp_solver="osqp"))
    return {
        f"collection shard ({n_collect} rollouts)": shard,
        "wbic, 5 commands": arrays(params),
        "jtf, 5 commands": arrays(jtf),
        "payload 5 kg": arrays(with_disturbance(params, payload_kg=5.0, payload_offset_B_m=(0.05, 0.02, 0.0))),
        "push 30 N s": arrays(with_disturbance(params, push_impulse_Ns=30.0)),
        "friction 0.4": arrays(with_disturbance(params, friction_coefficient=0.4)),
        "osqp": arrays(osqp),
        "ramp profile": arrays(params, profile=ramp()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--rollouts", type=int, default=30)
    ap.add_argument("--out")
    ap.add_argument("--against")
    args = ap.parse_args()
    params = load_params(args.params)
    before = json.loads(Path(args.against).read_text()) if args.against else {}
    digests, differ = {}, []
    for name, run in cases(params, args.rollouts).items():
        digests[name] = run()
        same = "" if name not in before else ("  same" if before[name] == digests[name] else "  DIFFERS")
        if same == "  DIFFERS":
            differ.append(name)
        print(f"{name:32s} {digests[name]}{same}", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(digests, f, indent=1)
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
