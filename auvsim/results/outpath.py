"""Where results are written: owns the output names auvsim refuses (an existing file without
``--force``, what is not a regular file, an input, auvsim's own side files: a lock, a temporary
name, a name inside a sweep's journal; a name too long once auvsim's suffixes are added), the
names it derives from an output (its journal, locks, temporary files) with the journal's
manifest, and the temporary file beside an output that replaces it atomically and only while its
name still holds auvsim's file. Raises ``OutputError`` (exit 2 in the command).
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

from ..core.errors import OutputError

# names auvsim derives from an output name NAME, beside it: the journal of a sweep (NAME.journal), the
# locks (NAME.lock, NAME.journal.lock), an untrusted output set aside (NAME.unreadable, then .unreadable.N);
# and temporary ones: .NAME.tmp-PID, .NAME.lock.tmp-PID, .NAME.journal.lock.tmp-PID (each maybe -N)
TEMP_SUFFIXES = (".journal", ".lock", ".journal.lock", ".unreadable.99")
JOURNAL_SUFFIX = ".journal"
MANIFEST = "manifest.json"  # in a sweep's journal: what identifies the sweep (and the folder as auvsim's)


def journal_path(output: Path) -> Path:
    """The journal folder of the sweep output ``output``."""
    return output.with_name(output.name + JOURNAL_SUFFIX)


def read_manifest(folder: Path) -> dict | None:
    """The manifest of an auvsim journal in ``folder`` (a JSON object with ``auvsim_journal``, or
    the ``sweep_spec`` and ``scenario_yaml`` of a journal of auvsim 0.2.0); ``None`` if the folder
    has none (no such file, not a regular file, not JSON, not auvsim's). Follows no link."""
    import stat

    try:
        fd = os.open(Path(folder) / MANIFEST, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_size > 64 * 1024 * 1024:
            return None
        with os.fdopen(os.dup(fd), "rb") as fh:
            data = json.loads(fh.read().decode("utf-8"))
    except (OSError, ValueError):
        return None
    finally:
        os.close(fd)
    if isinstance(data, dict) and (
        data.get("auvsim_journal") == 1
        or isinstance(data.get("sweep_spec"), str)
        and isinstance(data.get("scenario_yaml"), str)
    ):
        return data
    return None


def inside_a_journal(path: Path) -> Path | None:
    """The auvsim journal folder that ``path`` would be written in, if any (its parent's name ends
    with ``.journal`` and it holds an auvsim manifest)."""
    parent = Path(path).parent
    if parent.name.endswith(JOURNAL_SUFFIX) and not parent.is_symlink() and read_manifest(parent) is not None:
        return parent
    return None


def _name_max(folder: Path) -> int:
    """The longest file name the file system of ``folder`` (or its nearest existing parent) allows."""
    p = folder
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return os.pathconf(p, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


def _same_file(a: Path, b) -> bool:
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def side_file(path: Path) -> str:
    """What makes ``path`` one of auvsim's own side files, which no result may replace (``""`` if
    nothing): a name of the form of auvsim's temporary files (``.NAME.tmp-PID``), an auvsim lock
    file, a name inside a sweep's journal folder."""
    from .outlock import is_auvsim_lock, is_temp_name

    if is_temp_name(path.name):
        return "the name has the form auvsim gives its temporary files (.NAME.tmp-PID)"
    journal = inside_a_journal(path)
    if journal is not None:
        return f"is inside the journal folder {journal} of an auvsim sweep"
    if is_auvsim_lock(path):
        return "is the lock file of another auvsim output"
    return ""


def check_output_path(path: Path, force: bool, inputs=(), force_name: str = "--force") -> None:
    """Refuse an existing file without ``force``; refuse what is not a regular file (a device, a
    FIFO, a symbolic link, a folder), one of the ``inputs``, one of auvsim's own side files
    (:func:`side_file`: a lock, a temporary name, a name inside a sweep's journal; also with
    ``force``), or a name too long for the file system once auvsim's temporary prefix and
    suffixes are added; create missing directories; check writability. Raises ``OutputError``."""
    import stat

    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):  # NotADirectory: the folder step reports it
        st = None
    except (OSError, ValueError) as exc:
        raise OutputError(f"{path}: not a usable output name ({getattr(exc, 'strerror', None) or exc})") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{path}: is a directory")
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise OutputError(
            f"{path}: exists and is not a regular file (a device, FIFO or link); auvsim only replaces regular files"
        )
    side = side_file(path)
    if side:
        raise OutputError(
            f"{path}: {side}; auvsim does not write a result there (not even with {force_name}); choose another output"
        )
    if st is not None and not force:
        raise OutputError(f"{path}: already exists; use {force_name} to overwrite")
    for inp in inputs:
        if inp is not None and _same_file(path, inp):
            raise OutputError(f"{path}: is an input of this command ({inp}); choose another output")
    temps = (f".{path.name}{sfx}.tmp-{os.getpid()}-99" for sfx in ("", ".lock", ".journal.lock"))
    longest = max(*(len(os.fsencode(t)) for t in temps), *(len(os.fsencode(path.name + sfx)) for sfx in TEMP_SUFFIXES))
    if longest > _name_max(path.parent):
        raise OutputError(
            f"{path}: the name is too long for its file system ({len(os.fsencode(path.name))} bytes; "
            f"auvsim adds up to {longest - len(os.fsencode(path.name))} for its temporary names, "
            f"the limit is {_name_max(path.parent)})"
        )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{path.parent}: cannot create directory ({exc.strerror or exc})") from None
    if not os.access(path.parent, os.W_OK):
        raise OutputError(f"{path.parent}: directory is not writable")


class Temp:
    """A temporary file auvsim created (exclusively) beside an output: its path and its inode, so
    that only that file is ever renamed or removed under its name."""

    def __init__(self, path: Path, ino: int, dev: int):
        self.path, self.ino, self.dev = path, ino, dev

    def is_ours(self) -> bool:
        """Whether the name still holds the file this process created."""
        try:
            st = os.lstat(self.path)
        except OSError:
            return False
        return (st.st_ino, st.st_dev) == (self.ino, self.dev)

    def remove(self) -> None:
        """Remove the temporary file if its name still holds ours (never another process' file)."""
        if self.is_ours():
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)


def new_temp(path: Path) -> Temp:
    """A new empty temporary file ``.NAME.tmp-PID`` beside ``path``, created exclusively: a file of
    that name that someone else left is never truncated (the next free ``.NAME.tmp-PID-N`` is taken)."""
    from .outlock import create_new

    p, fd = create_new(path.parent, path.name)
    try:
        st = os.fstat(fd)
    finally:
        os.close(fd)
    return Temp(p, st.st_ino, st.st_dev)


def replace_with_temp(tmp: Temp, path: Path) -> None:
    """Rename the temporary file ``tmp`` to ``path`` (replacing an earlier file there, which the
    caller checked), unless the temporary name no longer holds auvsim's file or ``path`` has become
    one of auvsim's side files meanwhile (``OutputError``: nothing is renamed)."""
    if not tmp.is_ours():
        raise OutputError(
            f"{tmp.path}: auvsim's temporary file was replaced or removed by another process while it "
            f"was written; {path} is not written"
        )
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    import stat

    if st is not None and not stat.S_ISREG(st.st_mode):
        raise OutputError(f"{path}: became a folder or another non-regular file while auvsim wrote it; not replaced")
    side = side_file(path)
    if side:
        raise OutputError(f"{path}: {side} (it became one while auvsim wrote its result); not replaced")
    os.replace(tmp.path, path)
