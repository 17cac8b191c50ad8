"""The ``auvsim`` command's standard streams: what it prints never fails the command's work, and
a stream that could not be written is told once, at the end, by its own exit code.

``auvsim`` writes its files first and prints about them after; an unwritable output (a full
device, a closed descriptor, a reader that went away) must neither turn a completed command into
an internal error nor stop a run half way (Rich's progress bar writes to stderr, from a thread).
:func:`guard` replaces ``sys.stdout`` and ``sys.stderr`` with text streams over a raw layer that
records the first write that fails and drops the rest, and that write what the locale's
encoding cannot hold as backslash escapes (``\\xe9``) instead of raising ``UnicodeEncodeError``.
A standard descriptor that was closed (``>&-``) is opened on ``/dev/null`` first, so that no file
the command opens takes its number (a C library's message to descriptor 2 would land in a
results file); a write to it then counts as a failed write. :func:`finish` turns the command's
own exit code and the streams' fate into the process's.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import select
import sys

EXIT_OUTPUT = 3  # the command completed, but what it prints could not all be written
EXIT_PIPE = 128 + 13  # 128 + SIGPIPE: the reader of the output went away, as for `yes | head -1`


class _Raw(io.RawIOBase):
    """A standard descriptor that never raises on write: the first error is kept in ``error``,
    the descriptor is pointed at /dev/null (nothing else fails on it again: a C library, the
    interpreter's last flush) and every later write is dropped."""

    def __init__(self, fd: int, was_closed: bool):
        super().__init__()
        self.fd = fd
        self.was_closed = was_closed
        self.error: OSError | None = None

    def writable(self) -> bool:
        return True

    def fileno(self) -> int:
        return self.fd

    def isatty(self) -> bool:
        return not self.was_closed and self.error is None and os.isatty(self.fd)

    def write(self, b) -> int:
        n = len(memoryview(b))
        if self.error is not None:
            return n
        if self.was_closed:
            self._failed(OSError(errno.EBADF, f"{os.strerror(errno.EBADF)} (it was closed)"))
            return n
        while True:
            try:
                return os.write(self.fd, b)
            except BlockingIOError:  # a non-blocking descriptor (a terminal left so): wait until it takes more
                select.select([], [self.fd], [])
            except OSError as exc:
                self._failed(exc)
                return n

    def _failed(self, exc: OSError) -> None:
        self.error = exc
        _to_devnull(self.fd)


def _to_devnull(fd: int) -> None:
    try:
        null = os.open(os.devnull, os.O_WRONLY)
    except OSError:
        return
    try:
        if null != fd:
            os.dup2(null, fd)
    finally:
        if null != fd:
            os.close(null)


def _is_open(fd: int) -> bool:
    try:
        os.fstat(fd)
    except OSError:
        return False
    return True


_RAW: dict[str, _Raw] = {}


def guard() -> None:
    """Make ``sys.stdout`` and ``sys.stderr`` the guarded streams described above (once per
    process; the command's start). Descriptor 0, if closed, is opened on /dev/null too."""
    if _RAW:
        return
    closed = {fd: not _is_open(fd) for fd in (0, 1, 2)}
    for fd in (0, 1, 2):  # in order: os.open takes the lowest free number
        if closed[fd]:
            null = os.open(os.devnull, os.O_RDWR)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
    for name, fd in (("stdout", 1), ("stderr", 2)):
        old = getattr(sys, name)
        try:
            if old is not None:
                old.flush()
        except (OSError, ValueError):
            pass
        raw = _Raw(fd, closed[fd])
        encoding = getattr(old, "encoding", None) or "utf-8"
        stream = io.TextIOWrapper(
            io.BufferedWriter(raw),
            encoding=encoding,
            errors="backslashreplace",
            line_buffering=bool(getattr(old, "line_buffering", name == "stderr")),
            write_through=bool(getattr(old, "write_through", False)),
        )
        _RAW[name] = raw
        setattr(sys, name, stream)


def failures() -> dict[str, OSError]:
    """The guarded streams whose writing failed, by name (``stdout``, ``stderr``): their first error."""
    for name in _RAW:
        # a stream replaced or closed by someone else: nothing to flush
        with contextlib.suppress(OSError, ValueError):
            getattr(sys, name).flush()
    return {name: raw.error for name, raw in _RAW.items() if raw.error is not None}


def finish(code: int) -> tuple[int, str | None]:
    """The process's exit code for a command that ended with ``code``, and a line to print on
    stderr (None: nothing to say). A command's own nonzero code (bad input, an internal error,
    a signal) stands. Otherwise a reader that went away (``EPIPE`` on either stream) is
    :data:`EXIT_PIPE`, quietly, as for any program in a pipeline whose reader left; any other
    failed write is :data:`EXIT_OUTPUT`, with one line when stderr still works."""
    lost = failures()
    if code != 0 or not lost:
        return code, None
    if any(exc.errno == errno.EPIPE for exc in lost.values()):
        return EXIT_PIPE, None
    exc = lost.get("stdout")
    if exc is None or "stderr" in lost:
        return EXIT_OUTPUT, None
    return EXIT_OUTPUT, (
        f"cannot write to standard output ({exc.strerror or exc}); what the command prints is "
        "lost, its work is done (any file it writes is written)"
    )
