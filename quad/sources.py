"""A hash of some of the package's source files: what a cached or collected artefact was made by."""

from __future__ import annotations

import hashlib
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent


def source_digest(rel_paths: tuple[str, ...], *, package: Path = PACKAGE, suffixes: tuple[str, ...] = (".py",)) -> str:
    """sha256 (16 hex digits) over the files at ``rel_paths`` (relative to the package; a folder
    means every file in it with one of ``suffixes``, recursively), names and contents, sorted."""
    digest = hashlib.sha256()
    for rel in rel_paths:
        path = package / rel
        files = sorted(f for f in path.rglob("*") if f.suffix in suffixes) if path.is_dir() else [path]
        for f in files:
            digest.update(f.relative_to(package).as_posix().encode() + b"\0" + f.read_bytes())
    return digest.hexdigest()[:16]
