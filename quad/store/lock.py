"""One owner per output directory: an exclusive lock any stage takes before writing a folder.

    with DirectoryLock(out_dir, stage="collect", log=print):
        ...  # only this process writes out_dir

The lock is the file ``<dir>.lock`` *beside* the directory (never inside it, so it is no part
of a DVC output's hash), held with ``fcntl.flock`` for the lifetime of the ``with`` block and
holding one JSON line ``{"pid", "host", "started"}`` of its holder.

- A second run fails at once with :class:`DirectoryLockedError`, one line naming the holder
  (pid, host, start time); it touches nothing in the directory.
- A lock file left by a process that died (a kill -9, a crash, a reboot) is stale: the
  kernel released its flock when the process ended, so the next run takes it over and says so
  (naming the dead holder). No pid guessing is involved, so a recycled pid cannot fool it.
- Taking and giving back the lock are never cut in two by a stage's SIGINT/SIGTERM
  (quad.stage.deferred_interrupts): an interrupted run leaves no lock file behind.
- flock is reliable on local filesystems; on NFS it depends on the server (lockd). Output
  directories on a shared filesystem should be written from one host at a time.
"""

from __future__ import annotations

import datetime
import fcntl
import json
import os
import socket
import sys
from collections.abc import Callable
from pathlib import Path

from quad.stage import deferred_interrupts


class DirectoryLockedError(OSError):
    """Another live process holds the directory's lock (named in the message)."""


def lock_path(directory: str | Path) -> Path:
    directory = Path(directory)
    return directory.with_name(directory.name + ".lock")


def _describe(info: dict) -> str:
    return f"pid {info.get('pid', '?')} on {info.get('host', '?')}, started {info.get('started', '?')}"


class DirectoryLock:
    """Exclusive lock of ``directory`` (see the module docstring); a context manager."""

    def __init__(self, directory: str | Path, *, stage: str, log: Callable[[str], None] | None = None):
        self.directory = Path(directory)
        self.path = lock_path(self.directory)
        self.stage = stage
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self._fd: int | None = None

    def acquire(self) -> None:
        with deferred_interrupts():
            self._acquire()

    def _acquire(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                info = _read(fd)
                os.close(fd)
                raise DirectoryLockedError(f"{self.directory}: in use by another {self.stage} run "
                                           f"({_describe(info)}); wait for it or stop it (lock {self.path})") from None
            try:                                 # the holder we waited on may have unlinked it meanwhile
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        previous = _read(fd)
        if previous:
            self.log(f"{self.stage}: taking over the stale lock {self.path} of a process that is gone "
                     f"({_describe(previous)})")
        info = {"pid": os.getpid(), "host": socket.gethostname(),
                "started": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
        os.fsync(fd)
        self._fd = fd

    def release(self) -> None:
        with deferred_interrupts():
            self._release()

    def _release(self) -> None:
        if self._fd is None:
            return
        os.ftruncate(self._fd, 0)       # an empty lock file is a released one, not a stale one
        os.unlink(self.path)
        fcntl.flock(self._fd, fcntl.LOCK_UN)
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> DirectoryLock:
        try:
            self.acquire()
        except BaseException:                # a signal acted on as acquire ends: give the lock back
            self.release()
            raise
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.release()
        except BaseException:                # a signal acted on just as release began: give it back anyway
            self.release()                   # (a stage ignores further signals while it cleans up)
            raise


def _read(fd: int) -> dict:
    try:
        text = os.pread(fd, 4096, 0).decode(errors="replace").strip()
        return json.loads(text) if text else {}
    except (OSError, ValueError, RecursionError):
        return {"pid": "?", "host": "?", "started": "? (unreadable lock file)"}
