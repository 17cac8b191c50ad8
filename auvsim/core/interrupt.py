"""Ctrl-C (and SIGTERM, SIGHUP) as a request, honoured at safe points.

Inside :func:`deferred` a SIGINT, SIGTERM or SIGHUP only sets a flag; the closed loop, the sweep's
parent loop and the writers call :func:`check` at points where stopping leaves
nothing half-done (between control steps, between finished cases, before a
file is renamed into place). A KeyboardInterrupt then never lands inside
compiled code, an HDF5 write or a library callback.
"""

from __future__ import annotations

import contextlib
import signal
import threading

_requested = False
_signum = 0
DEFERRED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def requested() -> bool:
    """True if Ctrl-C was pressed since :func:`deferred` began."""
    return _requested


def check() -> None:
    """Raise KeyboardInterrupt if Ctrl-C was pressed since :func:`deferred` began."""
    if _requested:
        raise KeyboardInterrupt


def exit_code() -> int:
    """The conventional exit code of the last deferred signal: 128 + its number (130 for Ctrl-C)."""
    return 128 + (_signum or int(signal.SIGINT))


def signal_name() -> str:
    """The name of the last deferred signal ("SIGINT" if none)."""
    return signal.Signals(_signum or signal.SIGINT).name


def _handler(signum, frame):  # noqa: ARG001
    global _requested, _signum
    _requested = True
    _signum = signum


@contextlib.contextmanager
def deferred():
    """Defer SIGINT, SIGTERM and SIGHUP to :func:`check` points (main thread only; elsewhere a
    no-op); one that is ignored (``SIG_IGN``, inherited from the parent) stays ignored.
    :func:`exit_code` tells which one came, after the block too."""
    global _requested, _signum
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _requested, _signum = False, 0
    # a signal this process was started with ignored stays ignored: ``nohup`` (SIGHUP) and a
    # shell's background job (SIGINT) rely on it, and a sweep under nohup stopped when its
    # terminal closed
    old = {s: signal.signal(s, _handler) for s in DEFERRED if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _requested = False
