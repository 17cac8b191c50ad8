"""The journal's log of summary-only cases (``OUT.journal/cases.log``), one record a case.

A record is the case's length, CRC-32 and payload (its key, its row, its error and summary as
JSON), written with one ``os.write``, so in the kernel's hands when the call returns; a record
cut short by a kill is detected and dropped (the log is cut back to its last whole record before
more is appended). The log starts with a signature line naming the journal's id: a file without
it is someone else's, never read, replaced or removed.
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import struct
import zlib
from pathlib import Path

import numpy as np

from ...results.runfile import new_temp
from .sidefiles import journal_error, read_head

LOG = "cases.log"  # in the journal: the summary-only cases, one record each
LOG_SIGNATURE = b"auvsim sweep journal log 1\n"
RECORD = struct.Struct("<4sII")  # a log record's head: magic, length of the payload, its CRC-32
RECORD_MAGIC = b"AVR1"


def is_log_name(name: str) -> bool:
    """Whether ``name`` is one the log writes in the journal folder (the log, its temporary file)."""
    return name == LOG or name.startswith(f".{LOG}.tmp")


def check_log(journal: Path, names: list[str], jid) -> None:
    """Refuse an auvsim journal whose log is not auvsim's (``OutputError``)."""
    if LOG in names:
        head = read_head(journal / LOG, 256) or b""
        if not head.startswith(LOG_SIGNATURE + f"journal {jid}\n".encode()):
            raise journal_error(journal / LOG, "is not the log auvsim writes in the sweep's journal")


class CaseLog:
    """The log of the journal ``journal`` (a :class:`.journal.Journal`)."""

    def __init__(self, journal):
        self.journal = journal
        self._fd: int | None = None
        self._end = 0  # the end of the log's last whole record

    @property
    def path(self) -> Path:
        return self.journal.path / LOG

    def _head(self) -> bytes:
        return LOG_SIGNATURE + f"journal {self.journal.id}\n".encode()

    def owns(self, p: Path) -> bool:
        return read_head(p, len(self._head())) == self._head()

    def owns_temp(self, p: Path) -> bool:
        return p.name.startswith(f".{LOG}.tmp-") and (read_head(p, len(self._head())) or b"") == self._head()

    def holds_cases(self) -> bool:
        return self._end > len(self._head())

    def cleared(self) -> None:
        self._end = 0

    def records(self):
        """The whole records of this journal's log, in order, as ``(key, row bytes, error,
        summary)`` (read as they come: a log of 200,000 cases is never in memory at once); a
        record cut short or damaged (a kill while it was written) ends the log there. Once
        exhausted, the end of the last whole record is ``self._end``."""
        for key, row, text in self._raw_records():
            rest = json.loads(text.decode("utf-8"))
            yield key, row, rest["error"], rest["summary"]

    def _raw_records(self):
        p = self.path
        head = self._head()
        try:
            fd = os.open(p, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
        except FileNotFoundError:
            return
        with os.fdopen(fd, "rb", buffering=1 << 20) as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode) or fh.read(len(head)) != head:
                return  # someone else's file (check_journal refuses it before a sweep runs)
            pos = len(head)
            while True:
                rec = fh.read(RECORD.size)
                if len(rec) < RECORD.size:
                    break
                magic, length, crc = RECORD.unpack(rec)
                if magic != RECORD_MAGIC:
                    break
                payload = fh.read(length)
                if len(payload) != length or zlib.crc32(payload) != crc:
                    break
                try:
                    key, row, text = self._split(payload)
                except (ValueError, struct.error, UnicodeDecodeError):
                    break
                pos += RECORD.size + length
                self._end = pos
                yield key, row, text
            self._end = pos

    def _split(self, payload: bytes) -> tuple:
        (klen,) = struct.unpack_from("<B", payload, 0)
        key = payload[1 : 1 + klen].decode("ascii")
        (rlen,) = struct.unpack_from("<I", payload, 1 + klen)
        start = 5 + klen
        row = payload[start : start + rlen]
        if rlen != self.journal.dtype.itemsize or len(row) != rlen:
            raise ValueError("row size")
        return key, row, payload[start + rlen :]

    def _open(self) -> None:
        """Open the log for appending: a new one (exclusively, with its signature line) or this
        journal's, cut back to its last whole record (a kill may have left part of one)."""
        p = self.path
        head = self._head()
        flags = os.O_WRONLY | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC
        if not os.path.lexists(p):  # a new log appears under its name with its signature line already
            tmp = new_temp(p)
            try:
                with open(tmp.path, "wb", buffering=0) as fh:
                    _write_all(fh.fileno(), head)
                _publish(tmp, p)
            finally:
                tmp.remove()
            self._end = len(head)
        if not self.owns(p):
            raise journal_error(p, "is not the log auvsim writes there")
        if self._end < len(head):
            for _record in self._raw_records():
                pass
        fd = os.open(p, flags)
        try:
            if os.fstat(fd).st_size > self._end:  # part of a record a kill left: dropped
                os.ftruncate(fd, self._end)
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd

    def close(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)

    def append(self, key: str, row: bytes, error: str, summary) -> tuple:
        """Append one case's record; returns the case as the log holds it (what the output then
        gets, as a resume would read it back)."""
        text = json.dumps({"error": error, "summary": summary}, default=_plain).encode("utf-8")
        kb = key.encode("ascii")
        payload = b"".join((struct.pack("<B", len(kb)), kb, struct.pack("<I", len(row)), row, text))
        if self._fd is None:
            self._open()
        try:
            _write_all(self._fd, RECORD.pack(RECORD_MAGIC, len(payload), zlib.crc32(payload)) + payload)
        except OSError:  # a full disk: leave no part of a record behind
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, self._end)
            raise
        self._end += RECORD.size + len(payload)
        rest = json.loads(text)
        return key, row, rest["error"], rest["summary"]


def _plain(o):
    """A summary value JSON does not know (a numpy scalar or array) as plain Python."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"a summary value of type {type(o).__name__} cannot be journaled")


def _publish(tmp, p: Path) -> None:
    """Give the finished temporary file ``tmp`` the name ``p`` if nothing holds it (a link never
    replaces; a file system without links: a rename once the name is seen free)."""
    try:
        os.link(tmp.path, p)
    except FileExistsError:
        return
    except OSError:
        if not os.path.lexists(p):
            os.rename(tmp.path, p)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]
