"""``python -m hystnarx`` and the ``hystnarx`` script run the command line
(:func:`hystnarx.cli.main`).

SIGINT / SIGTERM handlers go in before the command line is imported, so that a signal in
the first tenths of a second also ends the run with one line and status 130 / 143 (the
full handlers of :func:`hystnarx.cli.main` take over once it runs).
"""

from __future__ import annotations

import os
import signal
import sys


def _early_exit(signum: int, frame: object) -> None:
    del frame
    os.write(2, f"hystnarx: interrupted ({signal.Signals(signum).name})\n".encode())
    os._exit(128 + signum)


_early_exit.ends_the_process = True  # type: ignore[attr-defined]


def _install_early_handlers() -> None:
    for name in ("SIGINT", "SIGTERM"):
        sig = getattr(signal, name, None)
        if sig is not None and signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, _early_exit)


def run() -> int:
    """Entry point of the ``hystnarx`` script: ``main()`` with early signal handlers."""
    _install_early_handlers()
    from .cli import main

    return main()


if __name__ == "__main__":
    sys.exit(run())
