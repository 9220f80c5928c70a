"""Small file helpers shared by the stages: atomic writes, so a reader never sees half a file."""

from __future__ import annotations

import os
from pathlib import Path

PARTIAL_SUFFIX = ".partial"


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write to ``PATH.<pid>.partial`` (a name only this process uses), fsync, rename over PATH."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}{PARTIAL_SUFFIX}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)


def write_text_atomic(path: str | Path, text: str) -> None:
    write_bytes_atomic(path, text.encode())


def write_parquet_atomic(frame, path: str | Path) -> None:
    """A polars DataFrame as Parquet, written under a temporary name and renamed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}{PARTIAL_SUFFIX}")
    frame.write_parquet(tmp)
    tmp.replace(path)
