"""One writer per output: an advisory lock file ``OUT.lock`` beside the output, holding a signature
line and the writer's pid, taken (``fcntl.flock``, non-blocking) before any work and released at
exit; and the rule for every side file auvsim writes: it replaces or removes only files it can
prove it wrote.

The lock file is provably auvsim's: it is written complete (signature and pid) under a temporary
name created exclusively (``.OUT.lock.tmp-PID``), locked there, and only then linked to its name
(``link`` never replaces a file), so no auvsim process ever leaves an empty or unsigned file under
that name. An existing ``OUT.lock`` that is not an auvsim lock (another signature, empty, not a
regular file) is a refusal (``OutputError``, exit 2) naming it, never truncated nor removed; a
lock of auvsim 0.2.0 (its content a pid line alone) is still recognised. The kernel releases a
``flock`` when its process dies, however it dies, so a signed lock left by a killed process is
stale and simply taken over (its pid line rewritten). The file is removed on release, only while
the name still holds the inode this writer locked; a writer that locked a file another writer
has just removed checks the inode and tries again.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
import stat
from pathlib import Path

LOCK_SIGNATURE = b"auvsim output lock\n"  # the first line of every lock file auvsim writes
_LEGACY_LOCK = re.compile(rb"\A[0-9]{1,12}\n\Z")  # auvsim <= 0.2.0 wrote the pid alone
_TEMP = re.compile(r"\A\..+\.tmp-[0-9]+(-[0-9]+)?\Z")  # .NAME.tmp-PID[-N]: auvsim's temporary names


def lock_path(output: Path) -> Path:
    """The lock file of ``output``."""
    return output.with_name(output.name + ".lock")


def is_temp_name(name: str) -> bool:
    """Whether ``name`` has the form of auvsim's temporary files (``.NAME.tmp-PID``, ``.NAME.tmp-PID-N``)."""
    return bool(_TEMP.match(name))


def create_new(folder: Path, base: str) -> tuple[Path, int]:
    """Create a new, empty file ``.BASE.tmp-PID`` in ``folder`` exclusively (``O_EXCL``: an existing
    file of that name, whoever left it, is never opened, truncated nor replaced; the next free
    ``.BASE.tmp-PID-N`` is taken instead). Returns its path and a descriptor open for reading and
    writing (the caller closes it)."""
    stem = f".{base}.tmp-{os.getpid()}"
    for n in range(100):
        p = Path(folder) / (stem if n == 0 else f"{stem}-{n}")
        try:
            return p, os.open(p, os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        except FileExistsError:
            continue
    raise FileExistsError(errno.EEXIST, "100 temporary names are taken", str(Path(folder) / stem))


def _head(fd: int, n: int = 64) -> bytes:
    try:
        return os.pread(fd, n, 0)
    except OSError:
        return b""


def _signed(head: bytes) -> bool:
    return head.startswith(LOCK_SIGNATURE) or bool(_LEGACY_LOCK.match(head))


def is_auvsim_lock(path: Path) -> bool:
    """Whether ``path`` is a regular file that starts with auvsim's lock signature (or is a lock of
    auvsim 0.2.0); never follows a link, never blocks on a FIFO."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return False
    try:
        return stat.S_ISREG(os.fstat(fd).st_mode) and _signed(_head(fd))
    finally:
        os.close(fd)


def _holder(fd: int) -> str:
    """The pid the holder wrote into the lock file (an auvsim lock is written before it is linked
    to its name; a 0.2.0 writer wrote its pid just after taking the lock, so a reader that finds
    no pid looks again a few times, up to about 0.1 s, before it says "unknown pid")."""
    import time

    for _ in range(20):
        m = re.search(rb"^(?:pid )?([0-9]+)$", _head(fd, 256), re.M)
        if m:
            return f"pid {m.group(1).decode()}"
        time.sleep(0.005)
    return "unknown pid"


def _content() -> bytes:
    return LOCK_SIGNATURE + f"pid {os.getpid()}\n".encode()


def _not_ours(path: Path, output: Path, what: str):
    from ..core.errors import OutputError

    return OutputError(
        f"{path}: exists and is {what}, not an auvsim lock file; auvsim does not replace it (the lock "
        f"of the output {output}); move it away or choose another output"
    )


def _create_in_place(path: Path) -> int | None:
    """Where hard links are not supported: create the lock exclusively under its own name, lock it and
    sign it (an auvsim process that opens it in that instant finds it locked, or unsigned and says
    so). ``None`` if the name is taken."""
    from ..core.errors import OutputError

    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except FileExistsError:
        return None
    except OSError as exc:
        raise OutputError(f"{path}: cannot create the lock file ({exc.strerror or exc})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.write(fd, _content())
    except OSError as exc:
        os.close(fd)
        raise OutputError(f"{path}: cannot create the lock file ({exc.strerror or exc})") from None
    return fd


def _take(path: Path, output: Path) -> int:
    """The descriptor of ``path`` locked by this process, or raise ``OutputError``."""
    from ..core.errors import OutputError

    for _attempt in range(20):
        # 1. a new lock: written and locked under a temporary name, then linked (never replaces)
        try:
            tmp, fd = create_new(path.parent, path.name)
        except OSError as exc:
            raise OutputError(f"{path}: cannot create the lock file ({exc.strerror or exc})") from None
        try:
            os.write(fd, _content())
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            os.link(tmp, path)
            return fd
        except FileExistsError:
            os.close(fd)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK):
                raise OutputError(f"{path}: cannot create the lock file ({exc.strerror or exc})") from None
            fd = _create_in_place(path)  # a file system without hard links
            if fd is not None:
                return fd
        finally:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        # 2. the name is taken: only a signed lock is taken over, and only when nobody holds it
        try:
            fd = os.open(path, os.O_RDWR | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
        except FileNotFoundError:
            continue  # removed by its writer meanwhile: try again
        except OSError as exc:
            if exc.errno in (errno.ELOOP, errno.EISDIR):
                raise _not_ours(path, output, "a symbolic link" if exc.errno == errno.ELOOP else "a folder") from None
            raise OutputError(f"{path}: cannot open the lock file ({exc.strerror or exc})") from None
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise _not_ours(path, output, "not a regular file")
            head = _head(fd)
            if not _signed(head):
                if head == b"":
                    raise _not_ours(path, output, "empty")
                raise _not_ours(path, output, "a file of other content")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise OutputError(
                    f"{output}: in use by another auvsim process ({_holder(fd)}, lock file {path}); wait "
                    "for it to finish or choose another output"
                ) from None
            try:
                same = os.fstat(fd).st_ino == os.lstat(path).st_ino
            except OSError:
                same = False
            if same:  # a stale lock (its writer died): ours now, with our pid
                data = _content()
                os.pwrite(fd, data, 0)
                os.ftruncate(fd, len(data))
                return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)  # the file was removed (or replaced) by the writer before us: lock the new one
    raise OutputError(f"{path}: the lock file keeps changing; another process is using {output}")


@contextlib.contextmanager
def output_lock(output: Path):
    """Hold the lock of ``output`` for the ``with`` block; raise ``OutputError`` (exit 2) naming
    the other writer's pid when another auvsim process holds it, or naming the file when the lock's
    name holds a file that is not an auvsim lock."""
    path = lock_path(output)
    fd = _take(path, output)
    try:
        yield path
    finally:
        try:
            if os.fstat(fd).st_ino == os.lstat(path).st_ino:  # still ours under that name
                os.unlink(path)
        except OSError:
            pass
        os.close(fd)
