"""The ``quad`` command: SIGINT and SIGTERM are held while the CLI's modules load (numpy, MuJoCo,
numba: a second or so), so a Ctrl-C at start-up is acted on by the CLI's own handler (one line,
exit 130) instead of Python's default traceback. Kept apart from quad.cli, which tests and users
import as a library without touching their signals."""

from __future__ import annotations

import signal
import sys


def main() -> int:
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    from quad import cli

    return cli.main(signal_mask=previous)


if __name__ == "__main__":
    sys.exit(main())
