"""Helper processes die with the sweep that started them.

A sweep's local workers are started by its loky pool (:mod:`.executors`). Measured on 0.1: after
``kill -9`` of the sweep, its workers stayed alive for minutes (blocked on a pipe), holding the
resource tracker with them. On Linux each worker now asks the kernel for ``SIGKILL`` when its
parent, the sweep, dies (``prctl(PR_SET_PDEATHSIG)``, from the worker's initializer); the resource
tracker ends by itself once every holder of its pipe is gone.

The sweep names itself in :data:`ENV` in the environment of every process its pool starts
(workers and resource trackers): how the sweep (:func:`.executors.helpers`) and the tests find
them.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

ENV = "AUVSIM_LIFELINE_PARENT"
_PR_SET_PDEATHSIG = 1

_LIBC: list = []  # the C library's handle, once loaded


def _prctl():
    """``prctl`` of the C library this process runs on, looked up in the process's own symbols
    (``dlopen(NULL)``), without ``ctypes.util.find_library``: that runs ``ldconfig -p`` in a child
    process, in every worker as it started, and a child stopped (``SIGSTOP``) before its exec held
    its worker in ``vfork`` for ever, and was left behind holding the sweep's output pipes (seen
    in the suite: test_signal_with_stopped_workers_ends hung). None where there is none."""
    if not _LIBC:
        try:
            _LIBC.append(ctypes.CDLL(None, use_errno=True).prctl)
        except (OSError, AttributeError):
            _LIBC.append(None)
    return _LIBC[0]


def die_with_parent(parent_pid: int) -> bool:
    """Ask for ``SIGKILL`` when this process's parent dies; exit now if ``parent_pid`` (the
    expected parent) is already gone. Returns False where the kernel has no such request."""
    if not sys.platform.startswith("linux"):
        return False
    prctl = _prctl()
    if prctl is None:
        return False
    ok = prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    if os.getppid() != parent_pid:  # the parent died before the request was made
        os._exit(1)
    return ok
