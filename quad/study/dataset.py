"""Stage `dataset` (§IV-B): one row per rollout, read back from the MCAP logs.

Inputs of the network (eq. 15): the 12 Q weights (``q_roll`` ... ``q_vz``) and the 12-element
desired body state (``d_roll`` ... ``d_vz``) of eq. 6. The desired state of a constant command
is level, at the desired yaw and height, at the start position (zero: every rollout starts at
the origin), moving at (vx, vy): so of the 12 desired columns only ``d_vx`` and ``d_vy`` vary;
they are kept as the paper lists them.

Targets: the 12 per-element error norms (``e_roll`` ... ``e_vz``, quad.metrics) over the
samples at the MPC step, and ``e_composite``. A rollout that fell stopped early; its norms are
computed as if its last logged state and reference were held until the end of the planned
window (every missing MPC step repeats the last error), so that a Q that falls looks as bad as
it is rather than better for being short. Rollouts with status ``error`` have no steps and no
targets: they stay in the index, not here.

The split (train / val / test) is by rollout, from a permutation seeded by dataset.seed.

A collection under disturbances (stage ``robust_collect``) adds each rollout's draw as the columns
of quad.sim.disturbance_draw.DRAW_COLUMNS (``payload_kg``, its offset, ``friction_coefficient``,
the push), after the norms; ``fell`` is the fall label. A nominal collection has none of them.

The rollouts folder must prove itself before anything in it is used (:func:`build_dataset`): its
index carries the current fingerprint; its manifest (``manifest.json``, written by collect,
quad.study.collect) is present and well-formed, every file it lists is there with the size
and sha256 it records, it lists the index and every shard (no shard file unlisted); and, in the
one pass that decodes each shard, every row of the index equals what the shard itself records
about that rollout (Q, command, seed, outcome: every index column) and every rollout of the
shard has its row. Any mismatch raises one line naming the file, or the index row and column
(:class:`RolloutsFolderError`, a ValueError), and nothing is returned, so the stage writes nothing.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import polars as pl

from quad.columns import DESIRED_COLUMNS, INPUT_COLUMNS, NORM_COLUMNS, Q_COLUMNS, desired_state
from quad.config import Params
from quad.metrics import composite_norm, held_norms
from quad.parallel import ExecutorSpec, run_tasks
from quad.recording.mcap_log import read_shard
from quad.sim.disturbance_draw import DRAW_COLUMNS
from quad.store.io import (
    DATA_MAX_BYTES,
    InputFileError,
    input_sha256,
    parse_json,
    read_input_bytes,
    read_parquet_input,
    special_kind,
)
from quad.store.rollout_jobs import INDEX_SCHEMA, RolloutMeta, rollout_fingerprint
from quad.store.shards import INDEX_NAME, OUTPUT_MANIFEST_FORMAT, OUTPUT_MANIFEST_NAME

ROW_NUMBER = "index_row"
"""The key of a ShardJob row that holds its row number in the index (for messages)."""
RERUN = "the folder is not what collect wrote; rerun the collect stage"
MANIFEST_MAX_BYTES = 1 << 26
"""The bound on a rollouts manifest (some hundred bytes per shard)."""


class RolloutsFolderError(ValueError):
    """The rollouts folder does not prove itself (named in the one-line message)."""


def read_output_manifest(rollouts_dir: Path) -> dict[str, dict]:
    """The files the folder's manifest lists, ``{name: {"sha256", "size"}}``; raises if it is
    missing or not a manifest of this format."""
    path = rollouts_dir / OUTPUT_MANIFEST_NAME
    try:  # a regular file of bounded size, checked before it is opened: a FIFO never blocks
        data = read_input_bytes(path, what="rollouts manifest", max_bytes=MANIFEST_MAX_BYTES)
    except InputFileError as exc:
        if not exc.missing:
            raise RolloutsFolderError(str(exc)) from None
        raise RolloutsFolderError(f"{path}: no manifest (not written by a finished collect, or by older code); "
                                  "rerun the collect stage") from None
    try:
        manifest = parse_json(data.decode("utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise RolloutsFolderError(f"{path}: not a rollouts manifest (not JSON: {exc})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != OUTPUT_MANIFEST_FORMAT:
        found = manifest.get("format") if isinstance(manifest, dict) else None
        raise RolloutsFolderError(f"{path}: not a rollouts manifest of format {OUTPUT_MANIFEST_FORMAT} "
                                  f"(format {found!r}); rerun the collect stage")
    files = manifest.get("files")
    if not isinstance(files, dict) or not all(_is_entry(name, entry) for name, entry in files.items()):
        raise RolloutsFolderError(f"{path}: malformed: 'files' must map plain file names to "
                                  "{\"sha256\": 64 hex digits, \"size\": bytes}")
    return files


def _is_entry(name: object, entry: object) -> bool:
    """A manifest entry: a plain file name and its size and sha256."""
    return (isinstance(name, str) and name == Path(name).name and name not in ("", ".", "..")
            and isinstance(entry, dict) and isinstance(entry.get("size"), int) and entry["size"] >= 0
            and isinstance(entry.get("sha256"), str) and len(entry["sha256"]) == 64
            and all(c in "0123456789abcdef" for c in entry["sha256"]))


def verify_rollouts_folder(rollouts_dir: Path, index: pl.DataFrame) -> None:
    """The folder holds exactly the files its manifest lists, byte for byte, and the manifest lists
    the index and every shard the index names. Sizes and names first (cheap), then the hashes."""
    files = read_output_manifest(rollouts_dir)
    manifest = rollouts_dir / OUTPUT_MANIFEST_NAME
    if INDEX_NAME not in files:
        raise RolloutsFolderError(f"{manifest}: does not list {INDEX_NAME}; {RERUN}")
    for name, entry in sorted(files.items()):
        path = rollouts_dir / name
        kind = special_kind(path)
        if kind is not None:
            raise RolloutsFolderError(f"{path}: not a regular file ({kind}); {RERUN}")
        if not path.is_file():
            raise RolloutsFolderError(f"{path}: listed in {OUTPUT_MANIFEST_NAME} but missing; {RERUN}")
        size = path.stat().st_size
        if size != entry["size"]:
            raise RolloutsFolderError(f"{path}: {size} bytes, {OUTPUT_MANIFEST_NAME} records {entry['size']}; "
                                      f"{RERUN}")
    for path in sorted(rollouts_dir.glob("*.mcap")):
        if path.name not in files:
            raise RolloutsFolderError(f"{path}: a shard not listed in {OUTPUT_MANIFEST_NAME}; {RERUN}")
    seen: set[int] = set()
    for i, (rid, shard) in enumerate(index.select("rollout_id", "shard").iter_rows()):
        if rid in seen:
            raise RolloutsFolderError(f"{rollouts_dir / INDEX_NAME}: row {i}, column rollout_id: rollout {rid} "
                                      f"has an earlier row too; {RERUN}")
        seen.add(rid)
        if shard not in files or shard == INDEX_NAME:
            raise RolloutsFolderError(f"{rollouts_dir / INDEX_NAME}: row {i} (rollout {rid}), column shard: "
                                      f"{shard!r} is not a shard listed in {OUTPUT_MANIFEST_NAME}; {RERUN}")
    for name in [INDEX_NAME, *sorted(set(files) - {INDEX_NAME})]:
        digest = input_sha256(rollouts_dir / name, what="file of a rollouts folder", max_bytes=DATA_MAX_BYTES)
        if digest != files[name]["sha256"]:
            raise RolloutsFolderError(f"{rollouts_dir / name}: content differs from the sha256 in "
                                      f"{OUTPUT_MANIFEST_NAME}; {RERUN}")


def check_shard_metadata(path: Path, metas: dict[int, dict], rows: tuple[dict, ...], fingerprint: str) -> None:
    """Every index row of a shard equals what the shard records about that rollout (every index
    column, from the same RolloutMeta the index was written from), and every rollout of the shard
    has its row. Raises one line naming the index row and column, or the shard."""
    index_path = path.with_name(INDEX_NAME)
    for row in rows:
        rid, number = row["rollout_id"], row[ROW_NUMBER]
        where = f"{index_path}: row {number} (rollout {rid})"
        if rid not in metas:
            raise RolloutsFolderError(f"{where}, column shard: {path.name} records no rollout {rid}; {RERUN}")
        check_fingerprint(path, rid, metas[rid], fingerprint)
        try:
            recorded = RolloutMeta.from_record(metas[rid]).index_row(path.name)
        except (KeyError, TypeError, ValueError) as exc:
            raise RolloutsFolderError(f"{path}: rollout {rid}: unreadable metadata ({exc})") from None
        for column in [*INDEX_SCHEMA, *(c for c in DRAW_COLUMNS if c in row or c in recorded)]:
            if not _same(row.get(column), recorded.get(column)):
                raise RolloutsFolderError(f"{where}, column {column}: {row.get(column)!r}, but {path.name} records "
                                          f"{recorded.get(column)!r}; {RERUN}")
    unindexed = sorted(set(metas) - {row["rollout_id"] for row in rows})
    if unindexed:
        raise RolloutsFolderError(f"{path}: rollout {unindexed[0]} is recorded in the shard but in no row of "
                                  f"{INDEX_NAME}; {RERUN}")


def check_fingerprint(path: Path, rollout_id: int, meta: dict, fingerprint: str) -> None:
    """The shard's record of a rollout carries the current fingerprint of params and robot files."""
    if meta.get("fingerprint") != fingerprint:
        raise ValueError(f"{path}: rollout {rollout_id} was simulated under other parameters or robot files "
                         f"(fingerprint {meta.get('fingerprint')} != {fingerprint}); rerun the collect stage")


def _same(a: object, b: object) -> bool:
    """Equal values (NaN equals NaN: a value read back unchanged)."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


@dataclasses.dataclass(frozen=True)
class ShardJob:
    """One shard to read: its rows of the index, as dicts; rows of status ``error`` give no dataset row.

    check_index (the dataset stage): rows are *all* the shard's rows of the index, each with its row
    number in the index under ROW_NUMBER, checked against the shard's metadata before anything is
    computed (:func:`check_shard_metadata`). Without it (refine's own rounds), rows may be any of them."""

    path: Path
    params: Params
    fingerprint: str
    rows: tuple[dict, ...]
    check_index: bool = False


def shard_rows(job: ShardJob) -> list[dict]:
    """Dataset rows of one shard's rollouts with steps (worker function). Q, the command and
    the planned window come from the index (with check_index: checked first against the shard's
    own metadata, :func:`check_shard_metadata`); the steps from the shard, whose metadata must
    carry the current fingerprint."""
    params = job.params
    metas, arrays = read_shard(job.path, fields=("time_s", "state", "reference"))
    if job.check_index:
        check_shard_metadata(job.path, metas, job.rows, job.fingerprint)
    per_mpc = params.ticks_per_mpc // params.recording.collection_every_ticks
    out = []
    for index_row in job.rows:
        if index_row["status"] == "error":
            continue
        rid = index_row["rollout_id"]
        check_fingerprint(job.path, rid, metas.get(rid, {}), job.fingerprint)
        if rid not in arrays:
            raise ValueError(f"{job.path}: rollout {rid} is in the index but has no steps in its shard")
        a = arrays[rid]
        state, reference = a["state"][::per_mpc], a["reference"][::per_mpc]
        planned = round(float(index_row["planned_duration_s"]) / params.mpc.step_s)
        norms = held_norms(state, reference, planned)
        row = {"rollout_id": rid, "status": index_row["status"], "fell": bool(index_row["fell"]),
               "samples": state.shape[0], **{c: float(index_row[c]) for c in Q_COLUMNS}}
        row.update(dict(zip(DESIRED_COLUMNS, desired_state(params, index_row["vx"], index_row["vy"]).tolist(),
                            strict=True)))
        row.update(dict(zip(NORM_COLUMNS[:12], norms.tolist(), strict=True)))
        row["e_composite"] = composite_norm(norms)
        row.update({c: float(index_row[c]) for c in DRAW_COLUMNS if c in index_row})
        out.append(row)
    return out


def split_labels(rollout_ids: np.ndarray, *, seed: int, val_fraction: float, test_fraction: float) -> list[str]:
    """'train' / 'val' / 'test' for each id, from a permutation seeded by seed (order-independent)."""
    order = np.argsort(rollout_ids, kind="stable")
    n = len(rollout_ids)
    perm = np.random.default_rng(seed).permutation(n)
    n_test, n_val = round(n * test_fraction), round(n * val_fraction)
    labels = np.full(n, "train", dtype=object)
    labels[perm[:n_test]] = "test"
    labels[perm[n_test : n_test + n_val]] = "val"
    out = np.empty(n, dtype=object)
    out[order] = labels
    return out.tolist()


def build_dataset(params: Params, rollouts_dir: str | Path, *, workers: int = 0) -> pl.DataFrame:
    """The dataset frame of a finished collection (its index and shards), once the folder has
    proved itself (module docstring). In order: the index is there and carries the current
    fingerprint (the message that says "params or code changed"); the manifest and every file's
    size and sha256; then each shard, decoded once, against its rows of the index."""
    rollouts_dir = Path(rollouts_dir)
    index_path = rollouts_dir / INDEX_NAME
    if os.path.lexists(rollouts_dir) and not rollouts_dir.is_dir():
        kind = special_kind(rollouts_dir) or ("a dangling symlink" if rollouts_dir.is_symlink() else "a regular file")
        raise RolloutsFolderError(f"{rollouts_dir}: {kind}, not a rollouts folder (the collect stage's output)")
    if not index_path.exists():
        raise FileNotFoundError(f"{index_path}: no rollout index (run the collect stage first)")
    index = read_parquet_input(index_path, what="rollout index", max_bytes=DATA_MAX_BYTES)
    fp = rollout_fingerprint(params)
    every = params.recording.collection_every_ticks
    for column, want in (("fingerprint", fp), ("every_ticks", every)):
        if column not in index.columns:
            raise ValueError(f"{index_path}: no {column} column (written by older code); rerun the collect stage")
        other = index.filter(pl.col(column) != want)
        if other.height:
            raise ValueError(f"{index_path}: {other.height} of {index.height} rollouts have {column} "
                             f"{other[column][0]}, the current params and robot files give {want}; "
                             "rerun the collect stage")
    missing = [column for column in INDEX_SCHEMA if column not in index.columns]
    if missing:
        raise ValueError(f"{index_path}: no {missing[0]} column (written by older code); rerun the collect stage")
    verify_rollouts_folder(rollouts_dir, index)
    if index.filter(pl.col("status") != "error").height == 0:
        raise ValueError(f"{rollouts_dir}: no rollout with steps to learn from")
    numbered = index.with_row_index(ROW_NUMBER).sort("rollout_id")
    jobs = [ShardJob(rollouts_dir / name, params, fp, tuple(group.to_dicts()), check_index=True)
            for (name,), group in sorted(numbered.group_by("shard"), key=lambda g: g[0])]
    results: dict[int, list[dict]] = {}
    run_tasks(
        shard_rows, jobs, ExecutorSpec(kind="local", workers=workers), lambda i, rows: results.__setitem__(i, rows)
    )
    frame = pl.DataFrame([row for i in range(len(jobs)) for row in results[i]]).sort("rollout_id")
    d = params.dataset
    split = split_labels(
        frame["rollout_id"].to_numpy(), seed=d.seed, val_fraction=d.val_fraction, test_fraction=d.test_fraction
    )
    frame = frame.with_columns(pl.Series("split", split, dtype=pl.String))
    drawn = [c for c in DRAW_COLUMNS if c in index.columns]       # a disturbed collection's draws
    columns = ["rollout_id", "split", "status", "fell", "samples", *INPUT_COLUMNS, *NORM_COLUMNS, *drawn]
    return frame.select(columns)
