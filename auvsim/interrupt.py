"""Ctrl-C as a request, honoured at safe points.

Inside :func:`deferred` a SIGINT only sets a flag; the closed loop, the sweep's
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


def requested() -> bool:
    """True if Ctrl-C was pressed since :func:`deferred` began."""
    return _requested


def check() -> None:
    """Raise KeyboardInterrupt if Ctrl-C was pressed since :func:`deferred` began."""
    if _requested:
        raise KeyboardInterrupt


def _handler(signum, frame):  # noqa: ARG001
    global _requested
    _requested = True


@contextlib.contextmanager
def deferred():
    """Defer SIGINT to :func:`check` points (main thread only; elsewhere a no-op)."""
    global _requested
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _requested = False
    old = signal.signal(signal.SIGINT, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        _requested = False
