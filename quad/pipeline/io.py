"""Atomic file writes, the one home for them: a reader never sees half a file.

Every writer (the stages, the model file, ``quad sim``'s logs) writes under a temporary name that
only it owns (``NAME.<pid>.partial``, in the same folder), flushes it to disk, and renames it over
the final name; on an exception the temporary file is removed and the final name is untouched.
With ``overwrite=False`` the final name is taken only if it does not exist (a hard link, which
fails on an existing name, then the temporary name is removed): an existing file is never replaced.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

PARTIAL_SUFFIX = ".partial"


def partial_path(path: str | Path) -> Path:
    """The temporary name of ``path`` that this process owns: ``NAME.<pid>.partial`` beside it."""
    path = Path(path)
    return path.with_name(f"{path.name}.{os.getpid()}{PARTIAL_SUFFIX}")


@contextlib.contextmanager
def atomic_path(path: str | Path, *, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary path to write; on success it is synced and becomes ``path``.

    For writers that take a file name (np.savez through an open file, Parquet, MCAP, Rerun).
    ``overwrite=False`` raises FileExistsError, leaving both files alone, if ``path`` exists.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        if overwrite:
            os.replace(tmp, path)
        else:
            os.link(tmp, path)  # FileExistsError if path exists: never replaced
            os.unlink(tmp)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    _sync_dir(path.parent)


def _sync_dir(folder: Path) -> None:
    """Make the rename durable (a no-op where folders cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_bytes_atomic(path: str | Path, data: bytes, *, overwrite: bool = True) -> None:
    with atomic_path(path, overwrite=overwrite) as tmp, open(tmp, "wb") as f:
        f.write(data)


def write_text_atomic(path: str | Path, text: str, *, overwrite: bool = True) -> None:
    write_bytes_atomic(path, text.encode(), overwrite=overwrite)


def write_parquet_atomic(frame, path: str | Path) -> None:
    """A polars DataFrame as Parquet, written under a temporary name and renamed."""
    with atomic_path(path) as tmp:
        frame.write_parquet(tmp)
