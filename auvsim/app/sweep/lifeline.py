"""Helper processes die with the sweep that started them.

A sweep's local workers are forked by multiprocessing's forkserver, which the
sweep's process starts. Measured on 0.1: after ``kill -9`` of the sweep, the
forkserver and the workers stayed alive for minutes (blocked on a pipe),
holding the resource tracker with them. On Linux each of them now asks the
kernel for ``SIGKILL`` when its parent dies (``prctl(PR_SET_PDEATHSIG)``):
the forkserver when the sweep dies (by any signal, ``SIGKILL`` included),
each worker when the forkserver dies. The resource tracker ends by itself
once every holder of its pipe is gone.

This module is in the forkserver's preload list: importing it there arms the
forkserver, and makes it (and so every worker it forks) ignore SIGINT: Ctrl-C is the
sweep's to handle. Imported anywhere else it does nothing (the sweep's process
names its own pid in ``AUVSIM_LIFELINE_PARENT`` before the forkserver starts,
and only a process whose parent is that pid arms itself on import).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

ENV = "AUVSIM_LIFELINE_PARENT"
_PR_SET_PDEATHSIG = 1

# the forkserver's pid, set in the forkserver when it arms itself; its forked workers inherit it
SERVER_PID: int | None = None


_LIBC: list = []  # the C library's handle, once loaded (the forkserver's is inherited by its workers)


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


def arm_for_children() -> None:
    """Name this process as the parent whose death ends the forkserver it is about to start."""
    os.environ[ENV] = str(os.getpid())


def die_with_server() -> bool:
    """In a worker forked by the armed forkserver: ask for ``SIGKILL`` when the forkserver dies,
    and exit now if it is gone already. The expected parent is the pid the forkserver recorded
    when it armed, not ``os.getppid()`` at this call: a worker whose forkserver died between the
    fork and this call has been re-parented already, and would otherwise outlive the sweep
    (seen in CI: after ``kill -9`` of the sweep, such a worker waited on its own task queue and
    held the sweep's output pipe past the test's 30 s timeout)."""
    return die_with_parent(SERVER_PID if SERVER_PID is not None else os.getppid())


def _in_forkserver() -> bool:
    """Whether this import runs inside multiprocessing's forkserver (its ``main`` imports the
    preload list). A child of the sweep's process is not enough: a process that ran a sweep
    in-process keeps :data:`ENV` in its environment, and any program it starts afterwards, an
    ``auvsim sweep`` among them, is its child (seen: such a sweep armed itself on importing
    this module, and then ignored Ctrl-C)."""
    frame = sys._getframe()
    tail = os.path.join("multiprocessing", "forkserver.py")
    while frame is not None:
        if frame.f_code.co_name == "main" and frame.f_code.co_filename.endswith(tail):
            return True
        frame = frame.f_back
    return False


def _arm_if_forkserver() -> None:
    if _in_forkserver():
        arm_server()


def arm_server() -> None:
    """Arm this process as the sweep's forkserver if its parent is the sweep :data:`ENV` names
    (done on import inside the forkserver; a test's stand-in calls it)."""
    global SERVER_PID
    parent = os.environ.get(ENV, "")
    if parent.isdigit() and os.getppid() == int(parent) and os.getpid() != int(parent):
        die_with_parent(int(parent))
        SERVER_PID = os.getpid()
        # a Ctrl-C to the process group while the forkserver imports its preload list ended it
        # with a traceback, and the sweep with "EOFError: unexpected EOF" (issue 25); the server
        # ignores SIGINT only once that list is imported. Ignored from here, it is ignored in the
        # workers too from their first instruction (they start with the server's handlers).
        signal.signal(signal.SIGINT, signal.SIG_IGN)


_arm_if_forkserver()
