"""One writer per output: an advisory lock file ``OUT.lock`` beside the output, holding the
writer's pid, taken (``fcntl.flock``, non-blocking) before any work and released at exit.

The kernel releases a ``flock`` when its process dies, however it dies, so a lock file left
by a killed process is stale and simply taken over. The file is removed on release; a writer
that locked a file another writer has just removed checks the inode and tries again.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path


def lock_path(output: Path) -> Path:
    """The lock file of ``output``."""
    return output.with_name(output.name + ".lock")


def _holder(fd: int) -> str:
    """The pid the holder wrote into the lock file. A holder writes it just after taking the lock,
    so a reader that finds the file empty looks again a few times (up to about 0.1 s) before it
    says "unknown pid" (two runs started at once met exactly there)."""
    import time

    text = ""
    for _ in range(20):
        try:
            text = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
        except OSError:
            return "unknown pid"
        if text:
            break
        time.sleep(0.005)
    return f"pid {text}" if text.isdigit() else "unknown pid"


@contextlib.contextmanager
def output_lock(output: Path):
    """Hold the lock of ``output`` for the ``with`` block; raise ``OutputError`` (exit 2) naming
    the other writer's pid when another auvsim process holds it."""
    from ..core.errors import OutputError

    path = lock_path(output)
    for _attempt in range(20):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise OutputError(f"{path}: cannot create the lock file ({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            who = _holder(fd)
            os.close(fd)
            raise OutputError(f"{output}: in use by another auvsim process ({who}, lock file {path}); wait for it "
                              "to finish or choose another output") from None
        try:
            same = os.fstat(fd).st_ino == os.lstat(path).st_ino
        except OSError:
            same = False
        if same:
            break
        os.close(fd)  # the file was removed by the writer before us: lock the new one
    else:
        raise OutputError(f"{path}: the lock file keeps changing; another process is using {output}")
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield path
    finally:
        try:
            os.unlink(path)
        except OSError:
            pass
        os.close(fd)
