"""File reads and writes, the one home for them: inputs are regular files, a reader never sees half a file.

Inputs. An input (a params file, a profile, a Q schedule, a model file, a log to view, a stage's
input table, a file of a rollouts folder) must be a regular file of bounded size, or a symlink to
one: :func:`check_input_file` checks that with ``os.stat`` before anything opens the path, so a FIFO
(whose ``open`` blocks until a writer comes), a device (``/dev/zero`` never ends) or a socket is
refused in one line (:class:`InputFileError`, a ValueError) instead of hanging the run.
:func:`open_input_file` and the readers on it (:func:`read_input_bytes`, :func:`read_parquet_input`,
:func:`input_sha256`, :func:`read_stamp`) then open it without blocking (``O_NONBLOCK``) and check
the open file again, so a file swapped in between the check and the open is refused too.

Outputs. Every writer (the stages, the model file, ``quad sim``'s logs) writes under a temporary name that
only it owns (``NAME.<pid>.partial``, in the same folder), flushes it to disk, and renames it over
the final name; on an exception the temporary file is removed and the final name is untouched.
With ``overwrite=False`` the final name is taken only if it does not exist (a hard link, which
fails on an existing name, then the temporary name is removed): an existing file is never replaced.
Nor, whatever ``overwrite`` says, is an existing name that is not a regular file or a symlink to one
(a device, a FIFO, a socket, a folder): :func:`check_replaceable` refuses it
(:class:`NotReplaceableError`, an OSError) before the writer runs and again just before the rename.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

# ----------------------------------------------------------------------------- inputs

DATA_MAX_BYTES = 1 << 36
"""The bound on a data table read as an input: the dataset, a rollout index, a file of a rollouts folder."""
TABLE_MAX_BYTES = 1 << 30
"""The bound on a table of a few rows per grid node: the grid table, tuners' curves, a refine round's files."""
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)   # POSIX: opening a FIFO returns at once instead of blocking
_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


class InputFileError(ValueError):
    """An input path that cannot be read as a file: ``PATH: reason``, one line.

    ``path`` and ``reason`` are kept apart for callers that word the message their own way;
    ``missing`` is true when nothing is at the path.
    """

    def __init__(self, path: str | Path, reason: str, *, missing: bool = False):
        super().__init__(f"{one_line(path)}: {reason}")
        self.path, self.reason, self.missing = Path(path), reason, missing


class NotReplaceableError(OSError):
    """An output path that exists and is not a regular file (or a symlink to one): one line."""


def one_line(path: str | Path) -> str:
    """A path as text on one line (a newline in a file name would split a one-line message)."""
    return str(path).replace("\n", "\\n").replace("\r", "\\r")


def with_article(what: str) -> str:
    """``what`` with "a" or "an" before it, unless it starts with "the" (what callers name a file by)."""
    if what.startswith("the "):
        return what
    return f"{'an' if what[:1].lower() in 'aeiou' else 'a'} {what}"


def kind_of(mode: int) -> str:
    """What a file of this ``st_mode`` is, as a noun with its article ("a FIFO"); "a regular file" for one."""
    if stat.S_ISREG(mode):
        return "a regular file"
    return next((name for test, name in _KINDS if test(mode)), "not a file")


def special_kind(path: str | Path) -> str | None:
    """None if ``path`` is a regular file, a symlink to one, or names nothing that can be looked at (a
    dangling symlink, a name under a file, a folder this process cannot search: whatever opens or
    replaces it then fails on its own); otherwise what it is ("a FIFO", "a symlink to a character
    device", "a directory")."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    if stat.S_ISREG(mode):
        return None
    kind = kind_of(mode)
    return f"a symlink to {kind}" if os.path.islink(path) else kind


def check_input_file(path: str | Path, *, what: str, max_bytes: int) -> int:
    """Check, without opening it, that ``path`` is a regular file (a symlink to one is fine) of at
    most ``max_bytes`` bytes; returns its size. ``what`` names the file expected ("params file").

    Raises InputFileError: ``PATH: cannot read WHAT (No such file or directory)``, ``PATH: is a
    directory, not a WHAT``, ``PATH: not a regular file (a FIFO)``, ``PATH: too large: ...``.
    """
    try:
        st = os.stat(path)
    except OSError as exc:
        raise InputFileError(path, f"cannot read {what} ({exc.strerror or exc})",
                             missing=exc.errno == errno.ENOENT) from None
    return _check_stat(path, st, what=what, max_bytes=max_bytes)


def _check_stat(path: str | Path, st: os.stat_result, *, what: str, max_bytes: int) -> int:
    """The checks of :func:`check_input_file` on a stat result (of the path, or of the open file)."""
    if stat.S_ISDIR(st.st_mode):
        raise InputFileError(path, f"is a directory, not {with_article(what)}")
    if not stat.S_ISREG(st.st_mode):
        raise InputFileError(path, f"not a regular file ({special_kind(path) or kind_of(st.st_mode)})")
    if st.st_size > max_bytes:
        raise InputFileError(path, f"too large: {st.st_size} bytes; {with_article(what)} may hold at most "
                                   f"{max_bytes} bytes")
    return st.st_size


def open_input_file(path: str | Path, *, what: str, max_bytes: int) -> BinaryIO:
    """``path`` opened for reading in binary, after :func:`check_input_file`; never blocks.

    The open is non-blocking and the open file is checked again (``fstat``), so a FIFO or device
    put in the file's place after the check is refused as well. Raises InputFileError.
    """
    check_input_file(path, what=what, max_bytes=max_bytes)
    try:
        fd = os.open(path, os.O_RDONLY | _NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise InputFileError(path, f"cannot read {what} ({exc.strerror or exc})",
                             missing=exc.errno == errno.ENOENT) from None
    try:
        _check_stat(path, os.fstat(fd), what=what, max_bytes=max_bytes)
        if _NONBLOCK:
            os.set_blocking(fd, True)   # a regular file: reads behave as with open()
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_input_bytes(path: str | Path, *, what: str, max_bytes: int) -> bytes:
    """The bytes of a checked input file (:func:`open_input_file`); never more than ``max_bytes``.

    A file that grew past the bound after the check is refused (InputFileError, too large).
    """
    with open_input_file(path, what=what, max_bytes=max_bytes) as f:
        try:
            # the checked size and one byte more first (read(n) allocates n bytes: never max_bytes at
            # once), then blocks while the file grows, up to max_bytes + 1
            chunks, total, want = [], 0, os.fstat(f.fileno()).st_size + 1
            while total <= max_bytes and (chunk := f.read(min(want, max_bytes + 1 - total))):
                chunks.append(chunk)
                total, want = total + len(chunk), 1 << 20
        except OSError as exc:
            raise InputFileError(path, f"cannot read {what} ({exc.strerror or exc})") from None
    data = b"".join(chunks)
    if len(data) > max_bytes:
        raise InputFileError(path, f"too large: {with_article(what)} may hold at most {max_bytes} bytes")
    return data


def parse_json(data: bytes | str) -> Any:
    """json.loads, but JSON nested deeper than Python's recursion limit raises ValueError (as other
    malformed JSON does) rather than RecursionError: every reader's one-line error names its file."""
    try:
        return json.loads(data)
    except RecursionError:
        raise ValueError("JSON nested too deep") from None


def read_parquet_input(path: str | Path, *, what: str, max_bytes: int):
    """The polars DataFrame of a checked Parquet input (:func:`open_input_file`): the frame
    ``pl.read_parquet(path)`` gives, read from the open file. ``what`` names the table ("dataset").

    Raises InputFileError (a ValueError), one line naming the file: a folder, a FIFO, a device, a file
    over ``max_bytes`` or none (:func:`check_input_file`); ``PATH: cannot read WHAT (...)`` on a read
    error; ``PATH: not a readable WHAT (polars' first line)`` for a file that is not Parquet.
    """
    import polars as pl

    from quad.config.fields import short

    try:
        with open_input_file(path, what=what, max_bytes=max_bytes) as f:
            return pl.read_parquet(f)
    except OSError as exc:
        raise InputFileError(path, f"cannot read {what} ({exc.strerror or exc})") from None
    except pl.exceptions.PolarsError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputFileError(path, f"not a readable {what} ({short(first, 100, quote=False)})") from None


def input_sha256(path: str | Path, *, what: str, max_bytes: int) -> str:
    """The sha256 (hex) of a checked input file (:func:`open_input_file`), read once in blocks."""
    with open_input_file(path, what=what, max_bytes=max_bytes) as f:
        try:
            return hashlib.file_digest(f, "sha256").hexdigest()
        except OSError as exc:
            raise InputFileError(path, f"cannot read {what} ({exc.strerror or exc})") from None


STAMP_MAX_BYTES = 1 << 12


def read_stamp(path: str | Path) -> str | None:
    """The text, stripped, of a stamp a stage left in its own folder (a fingerprint); None where there is
    none, or it is not a regular file of at most STAMP_MAX_BYTES (then it does not match: it is redone)."""
    try:
        return read_input_bytes(path, what="stamp", max_bytes=STAMP_MAX_BYTES).decode("utf-8", "replace").strip()
    except InputFileError:
        return None


def check_replaceable(path: str | Path) -> None:
    """Raise NotReplaceableError unless ``path`` names nothing, a regular file, or a symlink to one
    (the only things an output may be renamed over)."""
    kind = special_kind(path)
    if kind is not None:
        raise NotReplaceableError(f"{one_line(path)}: {kind}, not a regular file; refusing to replace it")


# ----------------------------------------------------------------------------- outputs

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
    A ``path`` that exists and is not a regular file (or a symlink to one) raises NotReplaceableError
    (an OSError, one line), before the writer runs and again before the rename.
    """
    path = Path(path)
    check_replaceable(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        check_replaceable(path)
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
