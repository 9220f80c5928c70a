"""Inputs are regular files; outputs never replace anything else (quad.store.io).

A FIFO, a device or a socket given where a file is read (params, profile, Q schedule, MCAP log,
ensemble folder) is refused in one line with exit status 2, and never opened: a FIFO's open
blocks until a writer comes, so every run here has a timeout and a hang fails the test. An
output path naming a device, a FIFO or a symlink to one is refused whatever --force says, and
atomic_path refuses to rename over one. A symlink to a regular file is a fine input.
As in tests/test_hostile.py: the real CLI and stage scripts in subprocesses, exactly one line
on stderr naming the problem, no traceback, nothing on stdout, nothing in the folder changed.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import stat
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TIMEOUT_S = 60
SIM = ("-m", "quad.cli", "sim", "--vx", "0.1", "--vy", "0")


def _env() -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "DVC_NO_ANALYTICS": "1", "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("DISPLAY", None)           # quad view: no viewer can start here
    env.pop("WAYLAND_DISPLAY", None)
    return env


def _snapshot(folder: Path) -> dict[str, tuple]:
    """Every entry of ``folder`` by name: its kind (lstat), a symlink's target, a file's hash.
    Nothing is opened but regular files (a FIFO would block)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        mode = os.lstat(p).st_mode
        if stat.S_ISLNK(mode):
            out[str(p.relative_to(folder))] = ("link", os.readlink(p))
        elif stat.S_ISREG(mode):
            out[str(p.relative_to(folder))] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
        else:
            out[str(p.relative_to(folder))] = (stat.S_IFMT(mode),)
    return out


def _run(argv: tuple[str, ...], cwd: Path) -> dict:
    """Run ``python ARGV`` in ``cwd``; a run past TIMEOUT_S (a FIFO opened, blocking) fails the test."""
    before = _snapshot(cwd)
    try:
        proc = subprocess.run([sys.executable, *argv], cwd=cwd, env=_env(), capture_output=True, text=True,
                              timeout=TIMEOUT_S, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{' '.join(argv)}: hung for {TIMEOUT_S} s (a FIFO or device was opened)")
    return {"rc": proc.returncode, "stdout": proc.stdout, "stderr": proc.stderr, "same": _snapshot(cwd) == before}


def _check_one_line(r: dict, problem: str) -> None:
    lines = [ln for ln in r["stderr"].splitlines() if ln.strip()]
    assert "Traceback" not in r["stderr"], r["stderr"][-2000:]
    assert r["rc"] == 2, (r["rc"], r["stderr"][-2000:])
    assert len(lines) == 1, r["stderr"][-2000:]
    assert problem.lower() in lines[0].lower(), lines[0]
    assert r["stdout"] == "", r["stdout"][-500:]
    assert r["same"], "files created or changed"


def _is_char_device(path: str) -> bool:
    return stat.S_ISCHR(os.stat(path).st_mode)


@pytest.fixture()
def work(tmp_path) -> Path:
    """A folder with a good params.yaml, FIFOs under the names each reader expects, and symlinks."""
    (tmp_path / "params.yaml").write_bytes((REPO / "params.yaml").read_bytes())
    for name in ("fifo", "fifo.csv", "fifo.yaml", "fifo.parquet", "fifo.mcap", "out_fifo"):
        os.mkfifo(tmp_path / name)
    (tmp_path / "link_to_fifo.yaml").symlink_to(tmp_path / "fifo")
    (tmp_path / "link_to_fifo.mcap").symlink_to(tmp_path / "fifo.mcap")
    (tmp_path / "link_to_null").symlink_to("/dev/null")
    (tmp_path / "zero.csv").symlink_to("/dev/zero")
    return tmp_path


# ----------------------------------------------------------------------------- inputs, through the CLI

INPUT_CASES = [
    ("params-fifo", (*SIM, "--params", "fifo"), "fifo: not a regular file (a FIFO)"),
    ("params-link-to-fifo", (*SIM, "--params", "link_to_fifo.yaml"),
     "link_to_fifo.yaml: not a regular file (a symlink to a FIFO)"),
    ("profile-fifo-csv", ("-m", "quad.cli", "sim", "--profile", "fifo.csv"),
     "profile fifo.csv: not a regular file (a FIFO)"),
    ("profile-fifo-yaml", ("-m", "quad.cli", "sim", "--profile", "fifo.yaml"),
     "profile fifo.yaml: not a regular file"),
    ("profile-link-to-zero", ("-m", "quad.cli", "sim", "--profile", "zero.csv"),   # read forever before
     "profile zero.csv: not a regular file (a symlink to a character device)"),
    ("q-schedule-fifo", (*SIM, "--q-schedule", "fifo.parquet"),
     "--q-schedule: fifo.parquet: not a regular file (a FIFO)"),
    ("stage-params-fifo", (str(REPO / "stages" / "controller_report.py"), "fifo", "out.md", "out.json"),
     "controller_report: fifo: not a regular file (a FIFO)"),
    ("view-fifo", ("-m", "quad.cli", "view", "fifo.mcap"), "not a regular file (a FIFO)"),
    ("view-link-to-fifo", ("-m", "quad.cli", "view", "link_to_fifo.mcap"), "not a regular file (a symlink to a FIFO)"),
]


@pytest.mark.parametrize("case", INPUT_CASES, ids=[c[0] for c in INPUT_CASES])
def test_special_input_is_refused_in_one_line(case, work):
    _, argv, problem = case
    _check_one_line(_run(argv, work), problem)


# ----------------------------------------------------------------------------- outputs, through the CLI

OUTPUT_CASES = [
    ("mcap-dev-null", ("--mcap", "/dev/null"), "--mcap: '/dev/null' is a character device, not a regular file"),
    ("rrd-dev-null", ("--rrd", "/dev/null"), "--rrd: '/dev/null' is a character device, not a regular file"),
    ("mcap-fifo", ("--mcap", "out_fifo"), "--mcap: 'out_fifo' is a FIFO"),
    ("rrd-link-to-null", ("--rrd", "link_to_null"), "--rrd: 'link_to_null' is a symlink to a character device"),
]


@pytest.mark.parametrize("force", [True, False], ids=["force", "no-force"])
@pytest.mark.parametrize("case", OUTPUT_CASES, ids=[c[0] for c in OUTPUT_CASES])
def test_special_output_is_never_replaced(case, force, work):
    """Refused before any simulation, with or without --force; /dev/null stays a character device."""
    _, option, problem = case
    r = _run((*SIM, *option, *(["--force"] if force else [])), work)
    assert _is_char_device("/dev/null")
    _check_one_line(r, problem)
    assert stat.S_ISFIFO(os.lstat(work / "out_fifo").st_mode)
    assert os.readlink(work / "link_to_null") == "/dev/null"


def test_view_rrd_to_dev_null_is_refused(work):
    r = _run(("-m", "quad.cli", "view", "params.yaml", "--rrd", "/dev/null", "--force"), work)
    assert _is_char_device("/dev/null")
    _check_one_line(r, "--rrd: '/dev/null' is a character device, not a regular file")


# ----------------------------------------------------------------------------- readers, in a subprocess

def _python(code: str, cwd: Path) -> dict:
    """Run ``code`` in a fresh interpreter (a reader that opens a FIFO hangs there, not here)."""
    return _run(("-c", code), cwd)


ENSEMBLE_LOAD = """
import sys
from quad.surrogate.ensemble import Ensemble
try:
    Ensemble.load("ens")
except ValueError as exc:
    print(exc, file=sys.stderr)
    raise SystemExit(2) from None
"""


def test_ensemble_json_fifo_is_refused(work):
    (work / "ens").mkdir()
    os.mkfifo(work / "ens" / "ensemble.json")
    r = _python(ENSEMBLE_LOAD, work)
    _check_one_line(r, "ens/ensemble.json: not a regular file (a FIFO)")


def test_ensemble_member_fifo_is_refused(work):
    (work / "ens").mkdir()
    (work / "ens" / "ensemble.json").write_text('{"format": "quad-ensemble-1", "members": 1, "seeds": [0]}\n')
    os.mkfifo(work / "ens" / "member-00.npz")
    r = _python(ENSEMBLE_LOAD, work)
    _check_one_line(r, "ens/member-00.npz: not a regular file (a FIFO)")


@pytest.mark.parametrize("reader", ["list_rollouts", "read_shard"])
def test_mcap_fifo_is_refused_by_the_readers(reader, work):
    """The dataset stage reads shards through read_shard; quad view through list_rollouts."""
    r = _python(f"from quad.recording.mcap_log import RecordingError, {reader}\n"
                f"try:\n    {reader}('fifo.mcap')\nexcept RecordingError as exc:\n"
                "    print(exc, file=__import__('sys').stderr)\n    raise SystemExit(2)\n", work)
    _check_one_line(r, "fifo.mcap: not a regular file (a FIFO)")


# ----------------------------------------------------------------------------- in process


def test_check_input_file_names_each_problem(tmp_path):
    from quad.store.io import InputFileError, check_input_file

    (tmp_path / "small").write_bytes(b"12345")
    (tmp_path / "link").symlink_to(tmp_path / "small")
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "dangling").symlink_to(tmp_path / "nothing")
    assert check_input_file(tmp_path / "small", what="params file", max_bytes=5) == 5
    assert check_input_file(tmp_path / "link", what="params file", max_bytes=5) == 5
    for path, reason in [("fifo", "not a regular file (a FIFO)"),
                         ("/dev/zero", "not a regular file (a character device)"),
                         (".", "is a directory, not a params file"),
                         ("nothing", "cannot read params file (No such file or directory)"),
                         ("dangling", "cannot read params file (No such file or directory)"),
                         ("small", "too large: 5 bytes; a params file may hold at most 4 bytes")]:
        with pytest.raises(InputFileError) as info:
            check_input_file(tmp_path / path, what="params file", max_bytes=4)
        assert str(info.value) == f"{tmp_path / path}: {reason}"
        assert info.value.reason == reason


def test_read_input_bytes_reads_a_symlinked_file(tmp_path):
    from quad.store.io import read_input_bytes

    (tmp_path / "data").write_bytes(b"abc")
    (tmp_path / "link").symlink_to("data")
    assert read_input_bytes(tmp_path / "link", what="profile", max_bytes=3) == b"abc"


def test_a_symlink_to_a_regular_file_is_a_fine_input(tmp_path):
    import polars as pl

    from quad.config import load_params
    from quad.sim.profile import load_profile
    from quad.store.q_table import read_table

    (tmp_path / "real.yaml").write_bytes((REPO / "params.yaml").read_bytes())
    (tmp_path / "params.yaml").symlink_to(tmp_path / "real.yaml")
    assert load_params(tmp_path / "params.yaml") == load_params(REPO / "params.yaml")
    (tmp_path / "real.csv").write_text("t_s,vx_mps,vy_mps\n0,0,0\n2,0.3,0\n")
    (tmp_path / "profile.csv").symlink_to("real.csv")
    assert load_profile(tmp_path / "profile.csv").end_s == 2.0
    pl.DataFrame({"a": [1.0, 2.0]}).write_parquet(tmp_path / "real.parquet")
    (tmp_path / "table.parquet").symlink_to("real.parquet")
    assert read_table(tmp_path / "table.parquet", "Q schedule")["a"].to_list() == [1.0, 2.0]


def _socket_path(tmp_path: Path) -> Path:
    path = tmp_path / "sock"
    if len(str(path)) > 100:
        pytest.skip("tmp path too long for a unix socket")
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(path))
    s.close()
    return path


@pytest.mark.parametrize("target", ["fifo", "link_to_null", "link_to_fifo", "socket", "folder"])
def test_atomic_path_never_replaces_a_special_file(target, tmp_path):
    """The writer does not even run; the special file and its folder are as they were."""
    from quad.store.io import NotReplaceableError, atomic_path, write_bytes_atomic

    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "link_to_null").symlink_to("/dev/null")
    (tmp_path / "link_to_fifo").symlink_to("fifo")
    (tmp_path / "folder").mkdir()
    path = _socket_path(tmp_path) if target == "socket" else tmp_path / target
    before = _snapshot(tmp_path)
    ran = []
    with pytest.raises(NotReplaceableError) as info, atomic_path(path) as tmp:
        ran.append(tmp)
        tmp.write_bytes(b"x")
    assert not ran
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)
    assert isinstance(info.value, OSError)
    with pytest.raises(NotReplaceableError):
        write_bytes_atomic(path, b"x")
    assert _snapshot(tmp_path) == before
    assert _is_char_device("/dev/null")


def test_atomic_path_refuses_a_special_file_that_appeared_while_writing(tmp_path):
    """The last check, just before the rename: a FIFO made under the final name meanwhile stays."""
    from quad.store.io import NotReplaceableError, atomic_path

    path = tmp_path / "out.bin"
    with pytest.raises(NotReplaceableError, match="a FIFO, not a regular file"), atomic_path(path) as tmp:
        tmp.write_bytes(b"x")
        os.mkfifo(path)
    assert stat.S_ISFIFO(os.lstat(path).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]


def test_atomic_path_replaces_a_symlink_to_a_regular_file(tmp_path):
    """As before: the symlink is replaced by the new file, its target is left alone."""
    from quad.store.io import write_bytes_atomic

    (tmp_path / "target").write_bytes(b"old")
    (tmp_path / "out").symlink_to("target")
    write_bytes_atomic(tmp_path / "out", b"new")
    assert (tmp_path / "out").read_bytes() == b"new" and not (tmp_path / "out").is_symlink()
    assert (tmp_path / "target").read_bytes() == b"old"


def test_write_rrd_never_replaces_a_device(tmp_path):
    from quad.recording.rerun_log import write_rrd
    from quad.store.io import NotReplaceableError

    (tmp_path / "out.rrd").symlink_to("/dev/null")
    with pytest.raises(NotReplaceableError, match="a symlink to a character device"):
        write_rrd(None, tmp_path / "out.rrd", recording_id="x")   # refused before the log is looked at
    assert os.readlink(tmp_path / "out.rrd") == "/dev/null" and _is_char_device("/dev/null")


def test_check_outputs_accepts_a_symlink_to_a_regular_file_with_force(tmp_path):
    from quad.cli_checks import check_outputs

    (tmp_path / "old.mcap").write_bytes(b"old")
    (tmp_path / "out.mcap").symlink_to("old.mcap")
    check_outputs({"--mcap": str(tmp_path / "out.mcap")}, inputs=(), force=True)


def test_type_errors_read_an_integer(tmp_path):
    from quad.config import ConfigError, load_params

    text = (REPO / "params.yaml").read_text()
    assert "  rollouts: 45000\n" in text
    (tmp_path / "p.yaml").write_text(text.replace("  rollouts: 45000\n", "  rollouts: many\n", 1))
    with pytest.raises(ConfigError, match=r"collect\.rollouts: expected an integer, got 'many'"):
        load_params(tmp_path / "p.yaml")


# ----------------------------------------------------------------------------- stage input tables

def stage(name: str) -> str:
    return str(REPO / "stages" / f"{name}.py")


STAGE_INPUT_CASES = [
    ("grid-dataset-fifo", (stage("grid"), "params.yaml", "fifo.parquet", "g.parquet", "g.png"),
     "grid: fifo.parquet: not a regular file (a FIFO)"),
    ("grid-dataset-link-to-zero", (stage("grid"), "params.yaml", "zero.csv", "g.parquet", "g.png"),
     "grid: zero.csv: not a regular file (a symlink to a character device)"),
    ("train-dataset-fifo", (stage("train"), "params.yaml", "fifo.parquet", "model.npz", "ens", "m.json", "loss.csv"),
     "train: fifo.parquet: not a regular file (a FIFO)"),
    ("optimise-grid-fifo", (stage("optimise"), "params.yaml", "fifo.parquet", "ens", "q.parquet", "m.json"),
     "optimise: fifo.parquet: not a regular file (a FIFO)"),
    ("baselines-grid-fifo", (stage("baselines"), "params.yaml", "fifo.parquet", "base", "c.csv"),
     "baselines: fifo.parquet: not a regular file (a FIFO)"),
    ("refine-grid-fifo", (stage("refine"), "params.yaml", "fifo.parquet", "fifo.parquet", "ens", "fifo.parquet",
                          "ref", "r.parquet", "m.json", "c.csv"),
     "refine: fifo.parquet: not a regular file (a FIFO)"),
]


@pytest.mark.parametrize("case", STAGE_INPUT_CASES, ids=[c[0] for c in STAGE_INPUT_CASES])
def test_special_stage_input_is_refused_in_one_line(case, work):
    """A stage's input table (the dataset, the grid table) is checked before it is opened; outputs
    are at the top of the folder (a lock's parent folder would be new), so nothing at all is written."""
    _, argv, problem = case
    _check_one_line(_run(argv, work), problem)


def test_dataset_index_fifo_is_refused(work):
    (work / "rollouts").mkdir()
    os.mkfifo(work / "rollouts" / "index.parquet")
    r = _run((stage("dataset"), "params.yaml", "rollouts", "d.parquet"), work)
    _check_one_line(r, "dataset: rollouts/index.parquet: not a regular file (a FIFO)")


def test_dataset_manifest_and_listed_fifo_are_refused(work):
    """The manifest, and a file it lists, are read only once they prove to be regular files."""
    from quad.study.collect import OUTPUT_MANIFEST_FORMAT

    (work / "rollouts").mkdir()
    os.mkfifo(work / "rollouts" / "manifest.json")
    r = _python("import sys\nfrom pathlib import Path\nfrom quad.study.dataset import read_output_manifest\n"
                "try:\n    read_output_manifest(Path('rollouts'))\nexcept ValueError as exc:\n"
                "    print(exc, file=sys.stderr)\n    raise SystemExit(2)\n", work)
    _check_one_line(r, "rollouts/manifest.json: not a regular file (a FIFO)")
    os.unlink(work / "rollouts" / "manifest.json")
    (work / "rollouts" / "manifest.json").write_text(json.dumps(
        {"format": OUTPUT_MANIFEST_FORMAT, "files": {"index.parquet": {"sha256": "0" * 64, "size": 0}}}))
    os.mkfifo(work / "rollouts" / "index.parquet")
    r = _python("import sys\nimport polars as pl\nfrom pathlib import Path\n"
                "from quad.study.dataset import verify_rollouts_folder\n"
                "try:\n    verify_rollouts_folder(Path('rollouts'), pl.DataFrame())\nexcept ValueError as exc:\n"
                "    print(exc, file=sys.stderr)\n    raise SystemExit(2)\n", work)
    _check_one_line(r, "rollouts/index.parquet: not a regular file (a FIFO)")


def test_refine_round_files_and_stamps_never_open_a_fifo(tmp_path):
    """A refine round's saved state, and the fingerprint stamps of refine and baselines: a FIFO is refused
    (the state) or does not match (a stamp: the work is redone), never opened for reading."""
    from quad.store.io import InputFileError, read_parquet_input, read_stamp
    from quad.surrogate.ensemble import Ensemble

    os.mkfifo(tmp_path / "fifo")
    assert read_stamp(tmp_path / "fifo") is None
    assert read_stamp(tmp_path / "nothing") is None
    (tmp_path / "stamp").write_text("abc\n")
    assert read_stamp(tmp_path / "stamp") == "abc"
    with pytest.raises(InputFileError, match=r"fifo: not a regular file \(a FIFO\)"):
        Ensemble.__new__(Ensemble).with_state(tmp_path / "fifo")   # refused before any member is looked at
    with pytest.raises(InputFileError, match=r"fifo: not a regular file \(a FIFO\)"):
        read_parquet_input(tmp_path / "fifo", what="refine round's schedule", max_bytes=1 << 20)


def test_read_parquet_input_reads_what_read_parquet_reads(tmp_path):
    import polars as pl

    from quad.store.io import InputFileError, input_sha256, read_input_bytes, read_parquet_input

    frame = pl.DataFrame({"a": [1.0, float("nan"), None], "b": ["x", "y", None], "c": [1, 2, 3]})
    frame.write_parquet(tmp_path / "t.parquet")
    got = read_parquet_input(tmp_path / "t.parquet", what="dataset", max_bytes=1 << 36)
    assert got.equals(pl.read_parquet(tmp_path / "t.parquet"), null_equal=True) and got.schema == frame.schema
    data = (tmp_path / "t.parquet").read_bytes()
    assert input_sha256(tmp_path / "t.parquet", what="dataset", max_bytes=1 << 36) == hashlib.sha256(data).hexdigest()
    assert read_input_bytes(tmp_path / "t.parquet", what="dataset", max_bytes=1 << 40) == data  # no 1 TiB buffer
    (tmp_path / "bad.parquet").write_bytes(b"not parquet")
    with pytest.raises(InputFileError, match=r"bad\.parquet: not a readable dataset \(parquet"):
        read_parquet_input(tmp_path / "bad.parquet", what="dataset", max_bytes=1 << 20)


@pytest.mark.parametrize("kind", ["regular file", "character device", "symlink to a directory", "dangling symlink"])
def test_collect_refuses_an_output_path_that_is_not_a_folder_before_simulating(tmp_path, kind):
    """collect replaces its output folder whole: anything at the path that is not a real folder is
    refused in one line, and left as it was."""
    from quad.store.shards import CollectionError
    from quad.study.collect import check_output_folder

    out = tmp_path / "rollouts"
    if kind == "regular file":
        out.write_text("mine\n")
    elif kind == "character device":
        out = Path("/dev/null")
    elif kind == "symlink to a directory":
        (tmp_path / "real").mkdir()
        out.symlink_to(tmp_path / "real")
    else:
        out.symlink_to(tmp_path / "nowhere")
    with pytest.raises(CollectionError, match=rf"{out}: an? {kind}, not a folder"):
        check_output_folder(out)
    assert os.path.lexists(out) and (kind != "regular file" or out.read_text() == "mine\n")
