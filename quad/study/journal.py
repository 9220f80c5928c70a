"""The journal of a CMA-ES search run in simulation (stages adaptive_tune and robust_offset): one JSON
line per generation (and level) with the values told, appended as each generation ends, so that a
rerun replays what was told (CMA-ES asks the same candidates given its seed and the values) and
simulates only what is missing."""

from __future__ import annotations

import contextlib
import json
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

from quad.store.io import parse_json
from quad.store.lock import DirectoryLock


def read_journal(path: Path | None, key: tuple[tuple[str, type], ...]) -> dict[tuple, list[float]]:
    """{key values: values} of a journal, each line's key the fields ``key`` names, converted by their
    types (say (("load_kg", float), ("generation", int))). A last line cut off by an interrupt (no
    newline) is dropped from the file, so that the rerun appends after whole lines only."""
    if path is None or not path.exists():
        return {}
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
        path.write_text(text)
    out = {}
    for n, line in enumerate(text.splitlines(), 1):
        try:
            row = parse_json(line)
            out[tuple(kind(row[name]) for name, kind in key)] = [float(v) for v in row["values"]]
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{path}: line {n} is not a journal entry ({exc}); delete the file to start over") from exc
    return out


def append_journal(path: Path | None, entry: dict) -> None:
    """Append one generation's line (nothing without a journal)."""
    if path is not None:
        with path.open("a") as f:
            f.write(json.dumps(entry) + "\n")


@contextlib.contextmanager
def work_folder(work_dir: str | Path, *, stage: str, log: Callable[[str], None]) -> Iterator[Path]:
    """``work_dir`` owned by this run for the block (quad.store.lock: a second run of the stage on it
    is refused at once, one line naming the holder; nothing of it is touched) and removed when the
    block ends well; an interrupted or failed run leaves it for the rerun to resume from."""
    work = Path(work_dir)
    with DirectoryLock(work, stage=stage, log=log):
        work.mkdir(parents=True, exist_ok=True)
        yield work
        shutil.rmtree(work, ignore_errors=True)


def journal_in(work_dir: str | Path, fingerprint: str, log: Callable[[str], None], stage: str) -> Path:
    """The journal of this run in ``work_dir`` (made if need be): named by the first 16 hex of
    ``fingerprint`` (of the params, the code and the inputs), so a journal of other inputs is never
    replayed; those of other fingerprints are removed. Logs when one is resumed."""
    work = Path(work_dir)
    journal = work / f"journal-{fingerprint[:16]}.jsonl"
    work.mkdir(parents=True, exist_ok=True)
    for stale in work.glob("journal-*.jsonl"):
        if stale != journal:
            stale.unlink()
    if journal.exists():
        log(f"{stage}: resuming from {journal}")
    return journal
