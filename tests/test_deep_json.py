"""JSON nested deeper than Python's recursion limit, in every JSON the project reads (a manifest, a
journal, a lock file, an ensemble header, a model header, an MCAP log's metadata): one error naming
the file, never a RecursionError (which no stage reports in one line)."""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from quad.store.io import parse_json
from quad.store.lock import _read
from quad.study.dataset import OUTPUT_MANIFEST_NAME, read_output_manifest
from quad.study.journal import read_journal
from quad.surrogate.ensemble import Ensemble
from quad.surrogate.model_file import ModelFileError
from quad.surrogate.network import Surrogate

DEEP = "[" * 100_000 + "]" * 100_000


def test_parse_json_turns_deep_nesting_into_a_value_error():
    with pytest.raises(ValueError, match="nested too deep"):
        parse_json(DEEP)
    assert parse_json('{"a": [1, 2]}') == {"a": [1, 2]}


def test_a_deep_rollouts_manifest_is_named(tmp_path):
    (tmp_path / OUTPUT_MANIFEST_NAME).write_text(DEEP)
    with pytest.raises(ValueError, match=f"{OUTPUT_MANIFEST_NAME}: not a rollouts manifest"):
        read_output_manifest(tmp_path)


def test_a_deep_journal_line_is_named(tmp_path):
    journal = tmp_path / "j.jsonl"
    journal.write_text(json.dumps({"generation": 0, "values": [1.0]}) + "\n" + DEEP + "\n")
    with pytest.raises(ValueError, match=f"{journal}: line 2 is not a journal entry"):
        read_journal(journal, (("generation", int),))


def test_a_deep_lock_file_reads_as_unreadable(tmp_path):
    path = tmp_path / ".lock"
    path.write_text("[" * 4000)
    fd = os.open(path, os.O_RDONLY)
    try:
        assert _read(fd)["started"] == "? (unreadable lock file)"
    finally:
        os.close(fd)


def test_a_deep_ensemble_header_is_named(tmp_path):
    folder = tmp_path / "ens"
    folder.mkdir()
    (folder / "ensemble.json").write_text(DEEP)
    with pytest.raises(ValueError, match=r"ensemble\.json: not JSON"):
        Ensemble.load(folder)


def test_a_deep_model_header_is_named(tmp_path):
    path = tmp_path / "model.npz"
    out = io.BytesIO()
    np.savez(out, header=np.frombuffer(("[" * 20_000 + "]" * 20_000).encode(), dtype=np.uint8))
    path.write_bytes(out.getvalue())
    assert zipfile.is_zipfile(path)
    with pytest.raises(ModelFileError, match="header is not JSON"):
        Surrogate.load(path)


def test_a_deep_log_metadata_is_named(tmp_path):
    from mcap.writer import Writer

    from quad.recording.mcap_log import RecordingError, list_rollouts

    path = tmp_path / "log.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        writer.add_metadata("rollout/0", {"id": "0", "q": DEEP})
        writer.finish()
    with pytest.raises(RecordingError, match=f"{Path(path).name}: corrupt metadata"):
        list_rollouts(path)


def test_a_deep_shards_manifest_is_named(tmp_path):
    from quad.store.shards import MANIFEST_NAME, CollectionError, _read_manifest

    (tmp_path / MANIFEST_NAME).write_text(DEEP)
    with pytest.raises(CollectionError, match=f"{MANIFEST_NAME}: JSON nested too deep for a shard manifest"):
        _read_manifest(tmp_path, 4, "code")
