"""Starting a local Rerun viewer for ``quad view``: loopback by default, and never a hang.

The viewer is the ``rerun`` executable of this environment, started as its own process that
listens on ``bind`` (127.0.0.1 unless the user passes another address; rerun's own default is
every interface) at ``port``. If something already listens there, it is used, as ``rr.spawn``
does. :func:`start_viewer` waits at most ``timeout_s`` for the viewer's port and then checks the
process is still alive (a viewer without a display opens its port, then exits); any failure is a
:class:`ViewerError` with one line, within seconds.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

START_TIMEOUT_S = 10.0
ALIVE_CHECK_S = 1.0


class ViewerError(RuntimeError):
    """No viewer could be started or reached; the message says why."""


def _listening(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.2):
            return True
    except OSError:
        return False


def connect_host(bind: str) -> str:
    """The address to connect to a viewer bound to ``bind`` (all interfaces -> loopback)."""
    return {"0.0.0.0": "127.0.0.1", "::": "::1", "": "127.0.0.1"}.get(bind, bind)


def start_viewer(*, bind: str, port: int, timeout_s: float = START_TIMEOUT_S) -> str:
    """Make sure a viewer listens at (bind, port); returns its gRPC URL. Raises ViewerError."""
    host = connect_host(bind)
    url = f"rerun+http://{host if ':' not in host else f'[{host}]'}:{port}/proxy"
    if _listening(host, port):
        return url
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ViewerError("no display here (DISPLAY and WAYLAND_DISPLAY are unset)")
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not Path(exe).exists():
        raise ViewerError("the rerun executable is not installed")
    log = tempfile.TemporaryFile()  # noqa: SIM115 (the viewer's stderr; read only on failure)
    proc = subprocess.Popen([exe, "--bind", bind, "--port", str(port)], stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=log, start_new_session=True)
    deadline = time.monotonic() + timeout_s
    while not _listening(host, port):
        if proc.poll() is not None or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    end = time.monotonic() + ALIVE_CHECK_S
    while proc.poll() is None and time.monotonic() < end:
        time.sleep(0.05)
    if proc.poll() is not None or not _listening(host, port):
        if proc.poll() is None:
            proc.kill()
            proc.wait()
            reason = f"no viewer listening on {host}:{port} after {timeout_s:g} s"
        else:
            reason = f"the viewer exited with status {proc.returncode}: {_last_line(log)}"
        raise ViewerError(reason)
    return url


def _last_line(log) -> str:
    log.seek(0)
    lines = [ln for ln in log.read().decode(errors="replace").splitlines() if ln.strip()]
    text = lines[-1] if lines else "no message"
    return text if len(text) <= 200 else text[:200] + "..."
