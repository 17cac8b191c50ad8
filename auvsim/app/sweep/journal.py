"""The sweep's journal folder ``OUT.journal/``: the crash-safe record of the finished cases while a
sweep runs, from which ``--resume`` rebuilds an output it cannot trust.

This module owns the folder and its files but the log: its manifest (``manifest.json``: that the
folder is auvsim's, its random ``journal_id``, whether auvsim made it, the sweep it belongs to),
the marker (``writing``: the output is open for writing; a kill leaves it), the case files (a case
with its trajectories: ``c<key>.h5``, written under a temporary name and renamed, signed in its
HDF5 user block), and which of the folder's files are auvsim's (:func:`check_journal`, clearing
and removing only those). The summary-only cases are the log's (:mod:`.caselog`).

Only auvsim's own files are ever replaced or removed (docs/robustness.md, "Side files"): the
manifest names the folder auvsim's; the marker starts with a signature line; a case file carries
the signature, the journal id and its key in its HDF5 user block (the first 512 bytes, which HDF5
leaves to the user). A file of the folder without them (someone else's) is never imported,
replaced or removed, and a name auvsim needs that holds someone else's file is a refusal
(``OutputError``, exit 2).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
from pathlib import Path

import numpy as np

from ...results.runfile import MANIFEST, journal_path, new_temp, read_manifest
from . import caselog
from .sidefiles import journal_error, read_head

WRITING = "writing"  # in the journal while the output is open for writing (left behind by a kill)
MARKER_SIGNATURE = b"auvsim sweep journal: the output is open for writing\n"
CASE_SIGNATURE = b"auvsim sweep journal case 1\n"
USERBLOCK = 512  # bytes before a journal case file's HDF5 superblock: its signature
_KEY = re.compile(r"\Ac[0-9a-f]{16}\Z")
_LEGACY_MARKER = re.compile(rb"\A[0-9]{1,12}\n\Z")  # auvsim 0.2.0's marker: the writer's pid


class Journal:
    """The journal folder of the output ``output``, whose rows are of ``dtype``; only the sweep's
    parent process touches it."""

    def __init__(self, output: Path, dtype: np.dtype):
        self.path = journal_path(output)
        self.dtype = dtype
        self.id: str | None = None  # the folder's id (its manifest), once known
        self.made_folder = True  # auvsim made the folder (else it adopted one: never removed)
        self.log = caselog.CaseLog(self)

    # the folder, its manifest and its marker
    def take(self) -> None:
        """Make sure the folder is auvsim's (creating it when absent) and learn its id: a folder
        with an auvsim manifest keeps its id; an absent one is made; a folder without a manifest
        is adopted only when it holds none of the journal's names (:func:`check_journal`)."""
        manifest = read_manifest(self.path) if self.path.is_dir() and not self.path.is_symlink() else None
        if manifest is not None:
            jid = manifest.get("journal_id")
            self.id = jid if isinstance(jid, str) and re.fullmatch(r"[0-9a-f]{16}", jid) else None
            self.made_folder = bool(manifest.get("made_folder", True))  # 0.2.0's journals: made by auvsim
        else:
            check_journal_folder(self.path)
            try:
                os.mkdir(self.path)
                self.made_folder = True
            except FileExistsError:
                check_journal_folder(self.path)  # made meanwhile by someone else: adopted as check_journal allows
                self.made_folder = False
            self.id = None
        if self.id is None:
            self.id = secrets.token_hex(8)

    def taken(self) -> bool:
        """Whether this process took the folder (:meth:`take`) and it is still a folder."""
        return self.id is not None and self.path.is_dir() and not self.path.is_symlink()

    def write_manifest(self, sweep: dict) -> None:
        """What identifies this sweep and its journal folder (for a resume without the output):
        the folder's own keys, then ``sweep`` (its spec, scenario, inputs, ``summary_only``)."""
        data = {"auvsim_journal": 1, "journal_id": self.id, "made_folder": self.made_folder, **sweep}
        tmp = new_temp(self.path / MANIFEST)
        try:
            with open(tmp.path, "w", encoding="utf-8") as fh:
                fh.write(json.dumps(data))
            if not tmp.is_ours():
                raise journal_error(tmp.path, "was replaced while auvsim wrote it")
            os.replace(tmp.path, self.path / MANIFEST)
        finally:
            tmp.remove()

    def manifest(self):
        """The manifest as written (``FileNotFoundError`` if there is none, ``ValueError`` or
        another ``OSError`` if it cannot be read)."""
        return json.loads((self.path / MANIFEST).read_text(encoding="utf-8"))

    def mark(self) -> None:
        """Write the marker: the output is open for writing (a kill from here until :meth:`unmark`
        leaves it). Created exclusively; an existing one must be auvsim's."""
        p = self.path / WRITING
        data = MARKER_SIGNATURE + f"pid {os.getpid()}\n".encode()
        try:
            fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        except FileExistsError:
            if not is_marker(p):
                raise journal_error(p, "is not the marker auvsim writes there") from None
            fd = os.open(p, os.O_WRONLY | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC)
        try:
            os.write(fd, data)
        finally:
            os.close(fd)

    def unmark(self) -> None:
        """Remove the marker (the output is closed, or gone)."""
        p = self.path / WRITING
        if is_marker(p):
            with contextlib.suppress(FileNotFoundError, NotADirectoryError):
                p.unlink()

    def marked(self) -> bool:
        """Whether the marker is there: the output's last writer did not close it."""
        return is_marker(self.path / WRITING)

    # the case files (a case with its trajectories)
    def write_case_file(self, key: str, row_arr: np.ndarray, result: dict) -> Path:
        """Write the case file of ``key``, signed, under a temporary name renamed into place: its
        group ``case`` holds the row and error as attributes and the case's data (its trajectories
        as a run file's, or its summary as the attributes of ``summary``); returns its path. A name
        held by a file auvsim did not write is a refusal."""
        from ...results import h5io

        part = self.path / f"{key}.h5"
        tmp = new_temp(part)
        try:
            with h5io.writing(tmp.path, userblock_size=USERBLOCK) as j:
                _sign(tmp.path, CASE_SIGNATURE + self._case_tag(key))  # HDF5 never writes its user block
                _fill_case(j.create_group("case"), row_arr, result)
            if not tmp.is_ours():
                raise journal_error(tmp.path, "was replaced while auvsim wrote it")
            if os.path.lexists(part) and not self.is_case_file(part):
                raise journal_error(
                    part, "holds a file auvsim did not write, under the name of this case's journal file"
                )
            os.replace(tmp.path, part)
        finally:
            tmp.remove()
        return part

    def case_files(self):
        """The case files of this journal, by name, as ``(key, path)``."""
        for p in sorted(self.path.glob("c*.h5")):
            if self.is_case_file(p):
                yield p.stem, p

    def is_case_file(self, p: Path) -> bool:
        """A case file of this journal: signed in its user block with this journal's id and its
        own key, or a case file of auvsim 0.2.0 (unsigned: its one group ``case`` holds a row
        whose key is the file's name)."""
        head = read_head(p, USERBLOCK)
        if head is None:
            return False
        if head.startswith(CASE_SIGNATURE):
            return head[len(CASE_SIGNATURE) :].split(b"\0", 1)[0] == self._case_tag(p.name.split(".", 1)[0].lstrip("."))
        return bool(_KEY.match(p.stem)) and p.suffix == ".h5" and self._legacy_case(p)

    def _case_tag(self, key: str) -> bytes:
        return f"journal {self.id}\nkey {key}\n".encode()

    def _legacy_case(self, p: Path) -> bool:
        """An unsigned journal case file of auvsim 0.2.0: its group ``case`` has a ``row`` of this
        sweep's row size whose key is the file's name."""
        import h5py

        try:
            with h5py.File(p, "r") as f:
                g = f.get("case")
                if not isinstance(g, h5py.Group) or "row" not in g.attrs:
                    return False
                aid = g.attrs.get_id("row")
                if aid.get_storage_size() != self.dtype.itemsize:
                    return False
                row = np.frombuffer(bytes(g.attrs["row"]), dtype=self.dtype)
                return row["key"][0].decode("ascii", "replace") == p.stem
        except Exception:  # noqa: BLE001 - anything unreadable is not auvsim's
            return False

    # clearing and removing auvsim's files, never anyone else's
    def clear(self) -> None:
        """Remove the files of the folder that auvsim wrote (this journal's case files, its
        temporary files, the log, the marker), never anyone else's, never through a link."""
        j = self.path
        if j.is_symlink() or not j.is_dir():
            return
        self.log.close()
        ours = [p for p in j.iterdir() if self._is_ours(p)]  # all decided first: the log's side files by the log
        for p in ours:
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
        self.log.cleared()

    def _is_ours(self, p: Path) -> bool:
        name = p.name
        if name == WRITING:
            return is_marker(p)
        if caselog.is_log_name(name) and not name.startswith("."):
            return self.log.owns(p)
        if name.startswith(".") and ".tmp-" in name:  # auvsim's temporary files (a kill left them)
            return self._temp_is_ours(p)
        return name.startswith("c") and name.endswith(".h5") and self.is_case_file(p)

    def _temp_is_ours(self, p: Path) -> bool:
        """A temporary file of this journal a kill left: a case file being written (signed in its
        user block), the manifest or the log being written."""
        head = read_head(p, USERBLOCK)
        if head is None:
            return False
        if head.startswith(CASE_SIGNATURE):
            return self._case_tag(p.name[1:].split(".", 1)[0]) == head[len(CASE_SIGNATURE) :].split(b"\0", 1)[0]
        if p.name.startswith(f".{MANIFEST}.tmp-"):
            return head.startswith(b'{"auvsim_journal": 1, "journal_id": "' + (self.id or "").encode())
        return self.log.owns_temp(p)

    def remove(self) -> None:
        """The sweep is complete: remove auvsim's files of the folder, then the folder if auvsim
        made it and nothing else is in it (files someone else put there are left, with the folder)."""
        j = self.path
        if j.is_symlink() or not j.is_dir():
            return
        self.clear()
        with contextlib.suppress(OSError):
            if read_manifest(j) is not None:
                (j / MANIFEST).unlink()
        if self.made_folder:
            with contextlib.suppress(OSError):  # files auvsim did not write: left alone, with the folder
                j.rmdir()

    def holds_cases(self) -> bool:
        return self.log.holds_cases() or any(True for _ in self.case_files())


def _fill_case(g, row_arr, result) -> None:
    from ...results.h5io import put_attrs
    from ...results.runfile import write_run_group

    g.attrs["row"] = np.void(row_arr.tobytes())
    g.attrs["error"] = result["error"]
    if result["summary"] is None:
        return
    if result.get("trajectory") is not None:
        write_run_group(
            g, result["trajectory"], result["summary"], result["reference_altitude_m"], result["beta_max_rad"]
        )
    else:
        put_attrs(g.create_group("summary"), result["summary"])


def _sign(path: Path, data: bytes) -> None:
    """Write ``data`` at the start of ``path`` (a journal file's user block)."""
    fd = os.open(path, os.O_WRONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    try:
        os.pwrite(fd, data, 0)
    finally:
        os.close(fd)


def is_marker(p: Path) -> bool:
    """Whether ``p`` is the marker auvsim writes in a journal while the output is open (or 0.2.0's)."""
    head = read_head(p, 256)
    return head is not None and (head.startswith(MARKER_SIGNATURE) or bool(_LEGACY_MARKER.match(head)))


def _journal_name(name: str) -> bool:
    """Whether ``name`` is one auvsim writes in a journal folder (its own, or an adopted empty one)."""
    return (
        name in (MANIFEST, WRITING)
        or caselog.is_log_name(name)
        or name.startswith("c")
        and name.endswith(".h5")
        or name.startswith(".c")
        and ".tmp" in name
        or name.startswith(f".{MANIFEST}.tmp")
    )


def check_journal(path: Path) -> None:
    """Refuse an output whose journal (``OUT.journal``) is not auvsim's to use (raises
    ``OutputError``): a regular file, a symbolic link, a device; a folder without an auvsim
    manifest that holds files under the journal's names (someone else's folder: a folder without
    a manifest is used only when none of its names is one auvsim writes there, and then never
    removed); an auvsim journal whose marker or log is not auvsim's."""
    check_journal_folder(journal_path(path))


def check_journal_folder(journal: Path) -> None:
    """:func:`check_journal` of the folder ``journal`` itself."""
    from ...results.runfile import OutputError

    if journal.is_symlink():
        raise OutputError(f"{journal}: the sweep's journal is a symbolic link; remove it or choose another output")
    if journal.exists() and not journal.is_dir():
        raise OutputError(
            f"{journal}: the sweep's journal exists and is not a folder; remove it or choose another output"
        )
    if not journal.is_dir():
        return
    try:
        names = sorted(os.listdir(journal))
    except OSError as exc:
        raise OutputError(f"{journal}: the sweep's journal cannot be read ({exc.strerror or exc})") from None
    manifest = read_manifest(journal)
    if manifest is None:
        taken = [n for n in names if _journal_name(n)]
        if taken:
            raise OutputError(
                f"{journal}: a folder auvsim did not make (it holds no manifest of an auvsim journal) "
                f"holds {taken[0]}, a name the sweep's journal uses; auvsim does not replace or remove "
                "it; move the folder away or choose another output"
            )
        return
    if WRITING in names and not is_marker(journal / WRITING):
        raise journal_error(journal / WRITING, "is not the marker auvsim writes in the sweep's journal")
    caselog.check_log(journal, names, manifest.get("journal_id"))
