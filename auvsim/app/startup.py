"""The signals of the ``auvsim`` command's start-up: owns the deferral of SIGINT, SIGTERM and SIGHUP
from the process' first moment until a command defers them itself (:func:`auvsim.app.guard.guard`).

A signal that comes before a command defers it (the interpreter's imports, the options) is kept
for the command, so that Ctrl-C at start-up ends it with 128 + n and one line, not a traceback from
whatever module was importing. :mod:`auvsim.app.cli` installs it before its slow imports when this
process is the ``auvsim`` command, else :func:`auvsim.app.cli.main` does; never when a program
imports the module (its signals stay its own). Standard library only: importing it costs nothing.
"""

from __future__ import annotations

import signal
import sys
import threading

EARLY: list[int] = []  # the signals received outside the command's deferral, in order (never rebound)
DEFERRED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _early(signum, frame):  # noqa: ARG001
    EARLY.append(signum)


def defer_start_up() -> None:
    """Keep the start-up's signals in :data:`EARLY` (in the main thread; a signal ignored at start,
    as under ``nohup``, stays ignored)."""
    if threading.current_thread() is threading.main_thread():
        for s in DEFERRED:
            if signal.getsignal(s) is not signal.SIG_IGN:  # ignored at start (nohup): stays ignored
                signal.signal(s, _early)


def is_the_command() -> bool:
    """True in ``python -m auvsim`` and in the ``auvsim`` console script."""
    main_module = sys.modules.get("__main__")
    spec = getattr(main_module, "__spec__", None)
    if getattr(spec, "name", None) == "auvsim.__main__":
        return True
    return spec is None and bool(sys.argv) and sys.argv[0].rsplit("/", 1)[-1] == "auvsim"
