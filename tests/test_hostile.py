"""Hostile inputs, as a table, through the real CLI and stage scripts (subprocesses).

For every row: exit status 2, exactly one line on stderr naming the problem, no traceback,
nothing on stdout, and no file created or changed in the run's folder (hashed before and after).
Each row runs in its own folder (hard links of the shared inputs); the rows run two at a time.
None of them simulates: every check happens before any work.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import shutil
import socket
import subprocess
import sys
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import torch
from numpy.lib import format as npy_format

from quad.config import STATE_NAMES
from quad.surrogate.ensemble import Ensemble
from quad.surrogate.model_file import ModelFileError
from quad.surrogate.network import Normalisation, Surrogate, build_network

REPO = Path(__file__).resolve().parents[1]
GOOD = (REPO / "params.yaml").read_text()
_MASS_LINE = next(i for i, ln in enumerate(GOOD.splitlines(), 1) if ln.startswith("  mass_kg:"))
"""The line of robot.mass_kg in params.yaml: dup_key.yaml repeats it there."""
CLI = ("-m", "quad.cli")
SIM = (*CLI, "sim", "--vx", "0.1", "--vy", "0")
Q_COLS = [f"q_{s}" for s in STATE_NAMES]


def stage(name: str) -> str:
    return str(REPO / "stages" / f"{name}.py")


# ----------------------------------------------------------------------------- inputs


def _alias_bomb() -> str:
    """The billion-laughs pattern inside a list field: 9 levels of 9 aliases (~400 M numbers)."""
    lines = ["  vx_mps: &l0 [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]"]
    for k in range(1, 10):
        lines.append(f"  l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * 9) + "]")
    return GOOD.replace("  vx_mps: [-0.7, -0.35, 0.0, 0.35, 0.7]", "\n".join(lines), 1)


PARAMS_FILES: dict[str, str | bytes] = {
    "dup_key.yaml": GOOD.replace("  mass_kg:", "  mass_kg: 1.0\n  mass_kg:", 1),
    "dup_section.yaml": GOOD + "\nrobot: {}\n",
    "dup_q_set.yaml": GOOD.replace("    manual:", "    manual: {}\n    manual:", 1),
    "alias_bomb.yaml": _alias_bomb(),
    "alias_only.yaml": GOOD.replace("  mass_kg:", "  mass_kg: *m\n  old_mass_kg:", 1),
    "merge.yaml": "base: &b {a: 1}\nrobot:\n  <<: *b\n",
    "binary.yaml": bytes(range(256)) * 4,
    "latin1.yaml": GOOD.replace("trot |", "tr\u00f6t |").encode("latin-1"),
    "utf16.yaml": GOOD.encode("utf-16"),
    "empty.yaml": "",
    "comment_only.yaml": "# nothing here\n",
    "deep.yaml": "robot: " + "[" * 5000 + "]" * 5000 + "\n",
    "huge_int.yaml": GOOD.replace("rollouts: 45000", "rollouts: " + "9" * 5000, 1),
    "big_int.yaml": GOOD.replace("rollouts: 45000", "rollouts: " + "9" * 400, 1),
    "long_value.yaml": GOOD.replace("  kind: trot", "  kind: " + "x" * 200_000, 1),
    "oversized.yaml": GOOD + "#" * (1 << 20) + "\n",
    "top_list.yaml": "- 1\n- 2\n",
    "python_tag.yaml": "!!python/object/apply:os.system [echo pwned]\n",
    "int_key.yaml": GOOD + "\n1: 2\n",
    "malformed.yaml": "robot: [1, 2\nsim: }\n",
    "nan.yaml": GOOD.replace("  mass_kg: 15.098", "  mass_kg: .nan", 1),
    "wrong_type.yaml": GOOD.replace("  mass_kg: 15.098", "  mass_kg: heavy", 1),
    "stand.yaml": GOOD.replace("  kind: trot", "  kind: stand", 1),
    "ray_scheme.yaml": GOOD.replace('  ray_address: ""', '  ray_address: "ray:/head:10001"', 1),
    "ray_port.yaml": GOOD.replace('  ray_address: ""', '  ray_address: "ray://head:99999"', 1),
    "ray_no_port.yaml": GOOD.replace('  ray_address: ""', '  ray_address: "head node"', 1),
}


def _q_table(n_vx: int = 3, n_vy: int = 2) -> pl.DataFrame:
    nodes = [(vx, vy) for vx in np.linspace(-0.2, 0.2, n_vx) for vy in np.linspace(-0.1, 0.1, n_vy)]
    return pl.DataFrame({"node_vx": [a for a, _ in nodes], "node_vy": [b for _, b in nodes],
                         **{c: [10.0] * len(nodes) for c in Q_COLS}})


def _set(frame: pl.DataFrame, col: str, row: int, value) -> pl.DataFrame:
    values = frame[col].to_list()
    values[row] = value
    return frame.with_columns(pl.Series(col, values, dtype=frame.schema[col]))


def q_tables() -> dict[str, pl.DataFrame | bytes]:
    t = _q_table()
    dup = pl.concat([t.head(5), t.head(1)])
    return {
        "q_hole.parquet": t.head(5),
        "q_duplicate.parquet": pl.concat([t, t.head(1)]),
        "q_dup_for_hole.parquet": dup,
        "q_nan_node.parquet": _set(t, "node_vx", 2, float("nan")),
        "q_null_node.parquet": _set(t, "node_vy", 1, None),
        "q_nan_weight.parquet": _set(t, "q_roll", 3, float("nan")),
        "q_inf_weight.parquet": _set(t, "q_vz", 0, float("inf")),
        "q_zero_weight.parquet": _set(t, "q_pz", 0, 0.0),
        "q_negative_weight.parquet": _set(t, "q_wx", 4, -1.0),
        "q_zero_rows.parquet": t.head(0),
        "q_strings.parquet": t.with_columns(pl.col("q_roll").cast(pl.String)),
        "q_decimal.parquet": t.with_columns(pl.col("q_roll").cast(pl.Decimal(12, 3))),
        "q_decimal_node.parquet": t.with_columns(pl.col("node_vx").cast(pl.Decimal(12, 3))),
        "q_missing_column.parquet": t.drop("q_vz"),
        "q_not_parquet.parquet": b"PAR1 this is not parquet",
        "q_empty.parquet": b"",
    }


def _good_model() -> Surrogate:
    torch.manual_seed(0)
    norm = Normalisation(np.zeros(24), np.ones(24), np.zeros(13), np.ones(13))
    return Surrogate(build_network(24, 13, 2, 8), norm, hidden_layers=2, hidden_units=8)


def model_files(good: bytes) -> dict[str, bytes]:
    with np.load(io.BytesIO(good)) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(arrays["header"].tobytes())

    def npz(**changes) -> bytes:
        a = dict(arrays)
        for k, v in changes.items():
            k = k.replace("__", "/").replace("_dot_", ".")
            if v is None:
                a.pop(k)
            else:
                a[k] = v
        out = io.BytesIO()
        np.savez(out, **a)
        return out.getvalue()

    def head(**kw) -> np.ndarray:
        return np.frombuffer(json.dumps({**header, **kw}).encode(), dtype=np.uint8)

    nan_w = arrays["param/0.weight"].copy()
    nan_w[1, 2] = np.nan
    inf_norm = arrays["norm/target_scale"].copy()
    inf_norm[0] = np.inf
    compressed = io.BytesIO()
    np.savez_compressed(compressed, **arrays)
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0xFF
    npy = io.BytesIO()
    np.save(npy, np.zeros(3))
    absurd_npy = io.BytesIO()  # a first-layer member whose .npy header claims 8e6 x 24 floats (768 MB)
    with zipfile.ZipFile(io.BytesIO(good)) as zin, zipfile.ZipFile(absurd_npy, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "param/0.weight.npy":
                member = io.BytesIO()
                npy_format.write_array_header_1_0(member, {"descr": "<f4", "fortran_order": False,
                                                           "shape": (8_000_000, 24)})
                data = member.getvalue() + arrays["param/0.weight"].tobytes()
            zout.writestr(info.filename, data)
    return {
        "m_empty.npz": b"",
        "m_truncated.npz": good[: len(good) // 2],
        "m_not_zip.npz": b"hello, not a zip " * 10,
        "m_npy.npz": npy.getvalue(),
        "m_no_header.npz": npz(header=None),
        "m_bad_json.npz": npz(header=np.frombuffer(b"{nope", dtype=np.uint8)),
        "m_header_list.npz": npz(header=np.frombuffer(b"[1, 2]", dtype=np.uint8)),
        "m_absurd_units.npz": npz(header=head(hidden_units=10**9)),
        "m_absurd_layers.npz": npz(header=head(hidden_layers=-3)),
        "m_absurd_npy_shape.npz": absurd_npy.getvalue(),
        "m_nan_weight.npz": npz(param__0_dot_weight=nan_w),
        "m_inf_norm.npz": npz(norm__target_scale=inf_norm),
        "m_wrong_shape.npz": npz(param__0_dot_weight=np.zeros((3, 3), np.float32)),
        "m_missing_key.npz": npz(norm__input_std=None),
        "m_extra_key.npz": npz(param__9_dot_weight=np.zeros(2, np.float32)),
        "m_int_dtype.npz": npz(param__0_dot_bias=np.zeros(8, np.int64)),
        "m_compressed.npz": compressed.getvalue(),
        "m_crc.npz": bytes(flipped),
        "m_format.npz": npz(header=head(format="y" * 5000)),
        "m_columns.npz": npz(header=head(inputs=["a"] * 24)),
    }


MODEL_PROBLEMS = {
    "m_empty.npz": "empty file", "m_truncated.npz": "not a zip", "m_not_zip.npz": "not a zip",
    "m_npy.npz": "not a zip", "m_no_header.npz": "no header", "m_bad_json.npz": "not json",
    "m_header_list.npz": "not a json object", "m_absurd_units.npz": "hidden_units 1000000000",
    "m_absurd_layers.npz": "hidden_layers -3", "m_absurd_npy_shape.npz": "header declares shape (8000000, 24)",
    "m_nan_weight.npz": "param/0.weight holds non-finite", "m_inf_norm.npz": "target_scale holds non-finite",
    "m_wrong_shape.npz": "has shape (3, 3)", "m_missing_key.npz": "lacks 'norm/input_std'",
    "m_extra_key.npz": "unexpected array 'param/9.weight'", "m_int_dtype.npz": "dtype 'int64'",
    "m_compressed.npz": "is compressed", "m_crc.npz": "crc", "m_format.npz": "format 'yyy",
    "m_columns.npz": "other columns",
}


def _write_log(path: Path) -> None:
    """A small valid MCAP log (zeros: quad view reads it; no simulation)."""
    import dataclasses

    from quad.recording.mcap_log import LoggedRollout, ShardWriter

    k = 5
    shapes = {"time_s": (k,), "state": (k, 12), "reference": (k, 12), "forces_W": (k, 4, 3),
              "forces_mpc_W": (k, 4, 3), "contact": (k, 4), "q": (k, 12), "qd": (k, 12), "tau_Nm": (k, 12),
              "p_foot_W": (k, 4, 3), "foothold_W": (k, 4, 3), "command": (k, 2), "mpc_solve_s": (k,),
              "mpc_status": (k,), "base_pos_W": (k, 3), "base_quat_WB": (k, 4), "payload_kg": (k,),
              "load_estimate_kg": (k,)}
    arrays = {f.name: np.zeros(shapes[f.name]) for f in dataclasses.fields(LoggedRollout)
              if f.name not in ("meta", "estimate")}
    arrays["time_s"] = np.arange(k) * 0.01
    arrays["contact"] = np.ones((k, 4), bool)
    arrays["mpc_status"] = np.array(["solved"] * k)
    arrays["base_quat_WB"][:, 0] = 1.0
    with ShardWriter(path) as writer:
        writer.add(0, LoggedRollout(**arrays, meta={"id": 0, "q": [1.0] * 12, "command": [0.0, 0.0]}))


_HEADER = {"format": "quad-ensemble-1", "members": 1, "seeds": [0]}
ENSEMBLE_FOLDERS: dict[str, dict[str, bytes | None]] = {  # None: a good member file
    "ens_no_json": {"ensemble.json": b"", "member-00.npz": None},   # "" here: no ensemble.json at all
    "ens_bad_json": {"ensemble.json": b"{nope", "member-00.npz": None},
    "ens_json_list": {"ensemble.json": b"[1, 2]", "member-00.npz": None},
    "ens_format": {"ensemble.json": json.dumps({**_HEADER, "format": "y" * 5000}).encode(), "member-00.npz": None},
    "ens_zero_members": {"ensemble.json": json.dumps({**_HEADER, "members": 0, "seeds": []}).encode()},
    "ens_members_text": {"ensemble.json": json.dumps({**_HEADER, "members": "two"}).encode(), "member-00.npz": None},
    "ens_seed_count": {"ensemble.json": json.dumps({**_HEADER, "seeds": [0, 1]}).encode(), "member-00.npz": None},
    "ens_member_missing": {"ensemble.json": json.dumps({**_HEADER, "members": 2, "seeds": [0, 1]}).encode(),
                           "member-00.npz": None},
    "ens_extra_member": {"ensemble.json": json.dumps(_HEADER).encode(), "member-00.npz": None,
                         "member-01.npz": None},
}
ENSEMBLE_PROBLEMS = {
    "ens_no_json": "ens_no_json: not an ensemble folder (cannot read ensemble.json",
    "ens_bad_json": "ens_bad_json/ensemble.json: not json", "ens_json_list": "ensemble.json: not a json object",
    "ens_format": "ensemble.json: format 'yyy", "ens_zero_members": "ensemble.json: members 0, expected a count",
    "ens_members_text": "ensemble.json: members 'two'", "ens_seed_count": "seeds [0, 1], expected a list of 1",
    "ens_member_missing": "ens_member_missing/member-01.npz: missing; ensemble.json declares 2 members",
    "ens_extra_member": "declares 1 members, the folder also holds ['member-01.npz']",
}


def _ensemble_folder(folder: Path, files: dict[str, bytes]) -> None:
    """An ensemble folder: a one-member ensemble.json (unless ``files`` gives one; b"": none) and ``files``."""
    folder.mkdir()
    files = {"ensemble.json": json.dumps(_HEADER).encode(), **files}
    for name, data in files.items():
        if name != "ensemble.json" or data:
            (folder / name).write_bytes(data)


@pytest.fixture(scope="module")
def shared(tmp_path_factory) -> Path:
    """The inputs every row may use (each row gets hard links of them in its own folder)."""
    d = tmp_path_factory.mktemp("hostile_inputs")
    (d / "params.yaml").write_text(GOOD)
    for name, text in PARAMS_FILES.items():
        (d / name).write_bytes(text if isinstance(text, bytes) else text.encode())
    for name, table in q_tables().items():
        if isinstance(table, bytes):
            (d / name).write_bytes(table)
        else:
            table.write_parquet(d / name)
    _q_table().write_parquet(d / "q_good.parquet")
    _good_model().save(d / "model.npz")
    Ensemble.of_surrogates([_good_model()], [0]).save(d / "ens_good")
    for name, data in model_files((d / "model.npz").read_bytes()).items():
        (d / name).write_bytes(data)
        _ensemble_folder(d / f"ens_{Path(name).stem}", {"member-00.npz": data})
    _ensemble_folder(d / "ens_device", {})
    (d / "ens_device" / "member-00.npz").symlink_to("/dev/zero")
    member = (d / "model.npz").read_bytes()
    for name, files in ENSEMBLE_FOLDERS.items():
        _ensemble_folder(d / name, {k: member if v is None else v for k, v in files.items()})
    _write_log(d / "log.mcap")
    (d / "old.mcap").write_bytes(b"an earlier log: keep me")
    (d / "old.rrd").write_bytes(b"an earlier recording: keep me")
    (d / "old_report.md").write_text("an earlier report: keep me\n")
    (d / "a_file").write_text("a file, not a folder\n")
    (d / "adir").mkdir()
    (d / "adir" / "inside.txt").write_text("x\n")
    return d


# ----------------------------------------------------------------------------- the table

_OPT = lambda ens: (stage("optimise"), "params.yaml", "q_good.parquet", ens, "out/q.parquet", "out/m.json")  # noqa: E731
_VAL = lambda q: (stage("validate"), "params.yaml", q, "ens_good", "q_good.parquet", "q_good.parquet", "out/v",  # noqa: E731
                  "out/v.md", "out/v.json", "out/figs", "out/r.csv", "-", "-")
_OUT3 = ("out/d", "out/r.md", "out/m.json")

CASES: list[tuple[str, tuple[str, ...], str]] = [
    # params files, through quad sim --params
    *[(f"params-{n}", (*SIM, "--params", n), p) for n, p in [
        ("dup_key.yaml", f"'mass_kg': duplicate key (lines {_MASS_LINE} and {_MASS_LINE + 1})"),
        ("dup_section.yaml", "'robot': duplicate key"),
        ("dup_q_set.yaml", "'manual': duplicate key"),
        ("alias_bomb.yaml", "YAML anchor 'l0' refused"),
        ("alias_only.yaml", "YAML alias 'm' refused"),
        ("merge.yaml", "YAML anchor 'b' refused"),
        ("binary.yaml", "binary file"),
        ("latin1.yaml", "not UTF-8"),
        ("utf16.yaml", "binary file"),
        ("empty.yaml", "empty params file"),
        ("comment_only.yaml", "empty params file"),
        ("deep.yaml", "nested deeper than"),
        ("huge_int.yaml", "4300 digits"),
        ("big_int.yaml", "collect.rollouts: 9999"),
        ("long_value.yaml", "gait.kind: 'xxx"),
        ("oversized.yaml", "a params file may hold at most"),
        ("top_list.yaml", "top level must be a mapping"),
        ("python_tag.yaml", "could not determine a constructor"),
        ("int_key.yaml", "1: unknown key"),
        ("malformed.yaml", "malformed YAML: line 2"),
        ("nan.yaml", "robot.mass_kg: must be finite"),
        ("wrong_type.yaml", "robot.mass_kg: expected a float"),
        ("ray_scheme.yaml", "collect.ray_address: 'ray:/head:10001' is not '', 'auto' or [ray://]HOST:PORT"),
        ("ray_port.yaml", "collect.ray_address: 'ray://head:99999' has port '99999'"),
        ("ray_no_port.yaml", "collect.ray_address: 'head node' is not"),
        ("adir", "is a directory"),
        ("no_such.yaml", "cannot read params file"),
        ("/dev/zero", "/dev/zero: not a regular file (a character device)"),
    ]],
    # quad sim arguments
    ("sim-vx-absurd", (*CLI, "sim", "--vx", "1e6", "--vy", "0"), "--vx: 1000000.0 m/s is outside"),
    ("sim-vy-absurd", (*CLI, "sim", "--vx", "0", "--vy", "-40"), "--vy: -40.0 m/s is outside"),
    ("sim-vx-nan", (*CLI, "sim", "--vx", "nan", "--vy", "0"), "--vx: must be finite"),
    ("sim-vy-inf", (*CLI, "sim", "--vx", "0", "--vy", "inf"), "--vy: must be finite"),
    ("sim-vx-text", (*CLI, "sim", "--vx", "fast", "--vy", "0"), "invalid float value: 'fast'"),
    ("sim-no-vy", (*CLI, "sim", "--vx", "0.1"), "--vx and --vy (a constant command) or --profile"),
    ("sim-duration-zero", (*SIM, "--duration", "0"), "--duration: 0.0 s is outside"),
    ("sim-duration-negative", (*SIM, "--duration", "-5"), "--duration: -5.0 s is outside"),
    ("sim-duration-absurd", (*SIM, "--duration", "1e12"), "--duration: 1000000000000.0 s is outside"),
    ("sim-duration-nan", (*SIM, "--duration", "nan"), "--duration: must be finite"),
    ("sim-seed-negative", (*SIM, "--seed", "-1"), "--seed: -1 is outside"),
    ("sim-seed-huge", (*SIM, "--seed", "9" * 30), "--seed: 9999"),
    ("sim-q-empty", (*SIM, "--q", ""), "--q: empty"),
    ("sim-q-blank", (*SIM, "--q", "  "), "--q: empty"),
    ("sim-q-eleven", (*SIM, "--q", ",".join(["1"] * 11)), "nor 12 comma-separated"),
    ("sim-q-nan", (*SIM, "--q", ",".join(["1"] * 11 + ["nan"])), "finite and >= 0"),
    ("sim-q-negative", (*SIM, "--q=" + ",".join(["-1"] + ["1"] * 11)), "finite and >= 0"),
    ("sim-q-text", (*SIM, "--q", ",".join(["a"] * 12)), "not a number"),
    ("sim-q-long", (*SIM, "--q", "z" * 100_000), "--q: 'zzz"),
    ("sim-q-and-schedule", (*SIM, "--q", "manual", "--q-schedule", "q_good.parquet"), "give one of them"),
    ("sim-same-mcap-rrd", (*SIM, "--mcap", "out.x", "--rrd", "out.x"), "is also the --mcap path"),
    ("sim-same-via-dot", (*SIM, "--mcap", "out.x", "--rrd", "./out.x"), "is also the --mcap path"),
    ("sim-mcap-exists", (*SIM, "--mcap", "old.mcap"), "old.mcap' exists"),
    ("sim-rrd-exists", (*SIM, "--rrd", "old.rrd"), "old.rrd' exists"),
    ("sim-mcap-is-params", (*SIM, "--mcap", "params.yaml", "--force"), "is an input of this run"),
    ("sim-rrd-is-schedule", (*SIM, "--q-schedule", "q_good.parquet", "--rrd", "q_good.parquet", "--force"),
     "is an input of this run"),
    ("sim-mcap-dir", (*SIM, "--mcap", "adir"), "is a directory"),
    ("sim-mcap-no-folder", (*SIM, "--mcap", "no/such/folder/x.mcap"), "does not exist"),
    ("sim-mcap-under-file", (*SIM, "--mcap", "a_file/x.mcap"), "'a_file' is not a folder"),
    ("sim-rrd-unwritable", (*SIM, "--rrd", "/proc/x.rrd"), "cannot write in '/proc'"),
    ("sim-mcap-empty", (*SIM, "--mcap", ""), "--mcap: empty path"),
    ("sim-stand-moving", (*SIM, "--params", "stand.yaml"), "gait.kind is stand"),
    # Q schedules, through quad sim --q-schedule
    *[(f"qsched-{n}", (*SIM, "--q-schedule", n), p) for n, p in [
        ("q_hole.parquet", "5 rows do not form a 3 x 2 grid (no node at (0.2, 0.1))"),
        ("q_duplicate.parquet", "appears twice (rows 0 and 6)"),
        ("q_dup_for_hole.parquet", "appears twice (rows 0 and 5)"),
        ("q_nan_node.parquet", "row 2 has a non-finite node"),
        ("q_null_node.parquet", "row 1 has a non-finite node"),
        ("q_nan_weight.parquet", "row 3 has q_roll = nan"),
        ("q_inf_weight.parquet", "row 0 has q_vz = inf"),
        ("q_zero_weight.parquet", "row 0 has q_pz = 0.0"),
        ("q_negative_weight.parquet", "row 4 has q_wx = -1.0"),
        ("q_zero_rows.parquet", "has no rows"),
        ("q_strings.parquet", "column q_roll holds String, not floating-point or integer numbers"),
        ("q_missing_column.parquet", "lacks columns ['q_vz']"),
        ("q_not_parquet.parquet", "not a readable Q schedule"),
        ("q_empty.parquet", "not a readable Q schedule"),
        ("adir", "is a directory"),
        ("no_such.parquet", "cannot read Q schedule"),
        ("/dev/zero", "not a regular file"),
    ]],
    # quad view
    ("view-dir", (*CLI, "view", "adir"), "is a directory"),
    ("view-missing", (*CLI, "view", "no_such.mcap"), "no such file"),
    ("view-device", (*CLI, "view", "/dev/zero"), "not a regular file"),
    ("view-not-mcap", (*CLI, "view", "params.yaml"), "params.yaml"),
    ("view-no-viewer", (*CLI, "view", "log.mcap"), "cannot open a Rerun viewer here (no display"),
    ("view-no-rollout", (*CLI, "view", "log.mcap", "--rollout", "7"), "no rollout 7"),
    ("view-bad-port", (*CLI, "view", "log.mcap", "--port", "70000"), "--port: 70000"),
    ("view-rrd-exists", (*CLI, "view", "old.mcap", "--rrd", "old.rrd"), "old.rrd' exists"),
    ("view-rrd-is-log", (*CLI, "view", "old.mcap", "--rrd", "old.mcap", "--force"), "is an input of this run"),
    # stages: argument counts, missing and bad inputs
    *[(f"stage-{s}-argc{k}", (stage(s), *(["x"] * k)),
       f"{s}: expected {n} arguments, got {k}; usage: python stages/{s}.py")
      for s, n, k in [("controller_report", 3, 0), ("controller_report", 3, 4), ("dataset", 3, 1), ("grid", 4, 2),
                      ("train", 6, 0), ("optimise", 5, 6), ("validate", 12, 3),
                      ("collect", 5, 1), ("collect", 5, 3), ("baselines", 4, 3), ("refine", 9, 0),
                      ("profiles", 8, 7), ("robustness", 8, 5)]],
    ("stage-collect-missing-params", (stage("collect"), "no_such.yaml", "out/r", "out/w", "out/s.json", "out/c.json"),
     "no_such.yaml: cannot read params"),
    ("stage-empty-arg", (stage("controller_report"), "params.yaml", "", "out/m.json"), "REPORT_MD is empty"),
    ("stage-report-missing-params", (stage("controller_report"), "no_such.yaml", "old_report.md", "out/m.json"),
     "no_such.yaml: cannot read params file"),
    ("stage-report-dir-params", (stage("controller_report"), "adir", "out/r.md", "out/m.json"), "is a directory"),
    ("stage-report-binary", (stage("controller_report"), "binary.yaml", "old_report.md", "out/m.json"), "binary file"),
    ("stage-report-dup", (stage("controller_report"), "dup_key.yaml", "old_report.md", "out/m.json"), "duplicate key"),
    ("stage-report-stand", (stage("controller_report"), "stand.yaml", "old_report.md", "out/m.json"),
     "controller_report.vx_mps/vy_mps: gait.kind is stand"),
    ("stage-dataset-missing", (stage("dataset"), "params.yaml", "no_dir", "out/d.parquet"), "no rollout index"),
    ("stage-grid-missing", (stage("grid"), "params.yaml", "no_such.parquet", "out/g.parquet", "out/g.png"),
     "no_such.parquet"),
    ("stage-grid-not-parquet", (stage("grid"), "params.yaml", "binary.yaml", "out/g.parquet", "out/g.png"),
     "parquet"),
    # model files, as the member of an ensemble folder, through the optimise stage
    *[(f"model-{n}", _OPT(f"ens_{Path(n).stem}"), f"ens_{Path(n).stem}/member-00.npz: ") for n in
      ("m_empty.npz", "m_truncated.npz", "m_absurd_units.npz", "m_absurd_npy_shape.npz", "m_nan_weight.npz",
       "m_wrong_shape.npz")],  # every model row runs in process below too (the stage's import costs seconds)
    *[(f"model-{n}-problem", _OPT(f"ens_{Path(n).stem}"), MODEL_PROBLEMS[n]) for n in
      ("m_empty.npz", "m_nan_weight.npz")],   # the same runs' line also holds the model file's problem
    ("model-device", _OPT("ens_device"), "ens_device/member-00.npz: not a regular file"),
    # ensemble folders, through the optimise stage
    ("ensemble-is-a-file", _OPT("model.npz"), "model.npz: not an ensemble folder"),
    ("ensemble-missing", _OPT("no_such_dir"), "no_such_dir: not an ensemble folder"),
    *[(f"ensemble-{n}", _OPT(n), ENSEMBLE_PROBLEMS[n]) for n in ENSEMBLE_FOLDERS],
    # Q tables, through the stages that read the optimised schedule
    ("validate-nan", _VAL("q_nan_weight.parquet"),
     "q_nan_weight.parquet: Q weights must be finite and positive, row 3 has q_roll = nan"),
    ("refine-nan", (stage("refine"), "params.yaml", "q_good.parquet", "q_good.parquet", "ens_good",
                    "q_nan_weight.parquet", "out/r", "out/r.parquet", "out/m.json", "out/c.csv"),
     "q_nan_weight.parquet: Q weights must be finite and positive, row 3 has q_roll = nan"),
    ("validate-decimal", _VAL("q_decimal.parquet"), "q_decimal.parquet: column q_roll holds Decimal"),
    ("sim-schedule-decimal", (*SIM, "--q-schedule", "q_decimal_node.parquet"),
     "q_decimal_node.parquet: column node_vx holds Decimal"),
    ("validate-no-grid-index", _VAL("q_good.parquet"), "q_good.parquet: Q schedule table lacks the grid index "
     "columns ['ix', 'iy']"),
    ("refine-no-grid-index", (stage("refine"), "params.yaml", "q_good.parquet", "q_good.parquet", "ens_good",
                              "q_good.parquet", "out/r", "out/r.parquet", "out/m.json", "out/c.csv"),
     "q_good.parquet: Q schedule table lacks the grid index columns"),
    ("profiles-hole", (stage("profiles"), "params.yaml", "q_hole.parquet", *_OUT3, "out/figs", "-", "-"),
     "q_hole.parquet: 5 rows do not form a 3 x 2 grid"),
    ("robustness-missing", (stage("robustness"), "params.yaml", "no_such.parquet", *_OUT3, "out/f.png", "-", "-"),
     "no_such.parquet: cannot read Q schedule"),
    ("profiles-tuned-missing", (stage("profiles"), "params.yaml", "q_good.parquet", *_OUT3, "out/figs", "-",
                                "no_such.parquet"), "no_such.parquet: cannot read the baselines' tuned Q table"),
    ("profiles-tuned-not-tuned", (stage("profiles"), "params.yaml", "q_good.parquet", *_OUT3, "out/figs", "-",
                                  "q_good.parquet"), "q_good.parquet: the baselines' tuned Q table lacks columns"),
    ("robustness-refined-hole", (stage("robustness"), "params.yaml", "q_good.parquet", *_OUT3, "out/f.png",
                                 "q_hole.parquet", "-"), "q_hole.parquet: 5 rows do not form a 3 x 2 grid"),
]



def _snapshot(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _env() -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "DVC_NO_ANALYTICS": "1", "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("DISPLAY", None)  # quad view: no viewer can start here
    env.pop("WAYLAND_DISPLAY", None)
    return env


def _run(case: tuple[str, tuple[str, ...], str], shared: Path, root: Path) -> dict:
    name, argv, _ = case
    work = root / name.replace("/", "_")
    shutil.copytree(shared, work, symlinks=True, copy_function=os.link)
    before = _snapshot(work)
    t0 = time.monotonic()
    try:
        proc = subprocess.run([sys.executable, *argv], cwd=work, env=_env(), capture_output=True, text=True,
                              timeout=600)
        rc, out, err = proc.returncode, proc.stdout, proc.stderr
    except subprocess.TimeoutExpired as exc:  # this row fails alone, with what it printed
        rc, out, err = None, str(exc.stdout or ""), f"timed out after 600 s: {exc.stderr!r}"
    return {"rc": rc, "stdout": out, "stderr": err, "wall_s": time.monotonic() - t0,
            "same": _snapshot(work) == before, "new": sorted(set(_snapshot(work)) - set(before))}


@pytest.fixture(scope="module")
def results(shared, tmp_path_factory) -> dict[str, dict]:
    root = tmp_path_factory.mktemp("hostile_runs")
    cases = list({c[1]: c for c in CASES}.values())     # rows that differ only in the problem run once
    with ThreadPoolExecutor(2) as pool:
        by_argv = dict(zip([c[1] for c in cases], pool.map(lambda c: _run(c, shared, root), cases), strict=True))
    return {c[0]: by_argv[c[1]] for c in CASES}


def _check(r: dict, problem: str) -> None:
    lines = [ln for ln in r["stderr"].splitlines() if ln.strip()]
    assert "Traceback" not in r["stderr"], r["stderr"][-2000:]
    assert r["rc"] == 2, (r["rc"], r["stderr"][-2000:])
    assert len(lines) == 1, r["stderr"][-2000:]
    assert len(lines[0]) <= 600, lines[0][:700]
    assert problem.lower() in lines[0].lower(), lines[0]
    assert r["stdout"] == "", r["stdout"][-500:]
    assert r["same"], f"files created or changed: {r['new']}"


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_hostile_input_is_one_line_exit_2_nothing_written(case, results):
    _check(results[case[0]], case[2])


def test_small_alias_bomb_is_refused_fast(results, shared):
    """A ~1 KB alias bomb (9^9 numbers if expanded) is refused at parse time, not expanded."""
    assert len(PARAMS_FILES["alias_bomb.yaml"]) < len(GOOD) + 1000
    assert results["params-alias_bomb.yaml"]["wall_s"] < 30


# ----------------------------------------------------------------------------- in process


@pytest.mark.parametrize("name", sorted(MODEL_PROBLEMS))
def test_every_bad_model_file_is_named(name, shared):
    """All model rows (also a folder), in process: the stage rows above show the stage's one line."""
    with pytest.raises(ModelFileError) as info:
        Surrogate.load(shared / name)
    message = str(info.value)
    assert "\n" not in message and len(message) < 300
    assert message.startswith(str(shared / name))
    assert MODEL_PROBLEMS[name].lower() in message.lower(), message


def test_good_model_and_schedule_load(shared):
    from quad.store.q_table import QSchedule

    model = Surrogate.load(shared / "model.npz")
    x = np.abs(np.random.default_rng(0).normal(size=(4, 24))) + 0.1
    assert np.array_equal(model.predict(x), _good_model().predict(x))
    assert np.allclose(QSchedule.load(shared / "q_good.parquet")(np.array([0.05, 0.0])), 10.0)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _fake_rerun(folder: Path, body: str) -> dict[str, str]:
    """A `rerun` executable on PATH that records its arguments, then runs ``body``."""
    exe = folder / "rerun"
    exe.write_text(f"#!{sys.executable}\nimport json, os, socket, sys, time\n"
                   f"open({str(folder / 'args.json')!r}, 'w').write(json.dumps([os.getpid(), sys.argv[1:]]))\n"
                   "a = sys.argv[1:]\nbind, port = a[a.index('--bind') + 1], int(a[a.index('--port') + 1])\n" + body)
    exe.chmod(0o755)
    return {"PATH": f"{folder}{os.pathsep}{os.environ['PATH']}", "DISPLAY": ":0"}


def _kill_recorded(folder: Path) -> None:
    path = folder / "args.json"
    if path.exists():
        pid = json.loads(path.read_text())[0]
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, 9)


def test_viewer_binds_loopback_unless_told(tmp_path, monkeypatch):
    from quad.viewer import start_viewer

    env = _fake_rerun(tmp_path, "s = socket.socket(); s.bind((bind, port)); s.listen(); time.sleep(60)\n")
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    port = _free_port()
    try:
        url = start_viewer(bind="127.0.0.1", port=port, timeout_s=20)
        _, argv = json.loads((tmp_path / "args.json").read_text())
        assert argv == ["--bind", "127.0.0.1", "--port", str(port)]
        assert url == f"rerun+http://127.0.0.1:{port}/proxy"
    finally:
        _kill_recorded(tmp_path)


def test_viewer_that_cannot_start_fails_within_seconds(tmp_path, monkeypatch):
    from quad.viewer import ViewerError, start_viewer

    env = _fake_rerun(tmp_path, "print('Error: no display for you', file=sys.stderr); sys.exit(1)\n")
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    t0 = time.monotonic()
    with pytest.raises(ViewerError, match="exited with status 1: Error: no display for you"):
        start_viewer(bind="127.0.0.1", port=_free_port(), timeout_s=20)
    assert time.monotonic() - t0 < 10


def test_viewer_that_never_listens_is_given_up(tmp_path, monkeypatch):
    from quad.viewer import ViewerError, start_viewer

    env = _fake_rerun(tmp_path, "time.sleep(60)\n")
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    t0 = time.monotonic()
    try:
        with pytest.raises(ViewerError, match="no viewer listening"):
            start_viewer(bind="127.0.0.1", port=_free_port(), timeout_s=1.5)
    finally:
        _kill_recorded(tmp_path)
    assert time.monotonic() - t0 < 8
