"""What every file auvsim keeps beside a sweep's output needs to stay off a user's files: reading
a file's first bytes without following a link or blocking on a FIFO (its signature, how auvsim
knows its own files), and the refusal naming a file that is not auvsim's (docs/robustness.md,
"Side files")."""

from __future__ import annotations

import os
import stat
from pathlib import Path


def read_head(p: Path, n: int) -> bytes | None:
    """The first ``n`` bytes of the regular file ``p`` (``None``: not a regular file, a link, unreadable)."""
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        return os.pread(fd, n, 0)
    except OSError:
        return None
    finally:
        os.close(fd)


def journal_error(p: Path, what: str):
    from ...results.runfile import OutputError

    return OutputError(
        f"{p}: {what}; auvsim replaces or removes only its own files (move it away and run the command again)"
    )
