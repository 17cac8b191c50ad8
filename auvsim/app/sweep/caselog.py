"""The journal's log of summary-only cases: an SQLite database (``OUT.journal/cases.sqlite``, in
WAL mode, one row per case, committed per case), and reading the log of auvsim 0.2
(``cases.log``) that a sweep begun by that version left.

SQLite does what the log of 0.2 did by hand (its record format, CRC-32, cut-back of a record a
kill left, signature line): a commit is in the kernel's hands when ``INSERT`` returns (WAL,
``synchronous=NORMAL``: safe against a kill of the process, as 0.2's log was, not against a power
cut), and a transaction a kill cut short is not there when the database is next opened. Chosen by
measurement (docs/architecture.md, "The sweep's store and its journal"). A full disk (``SQLITE_FULL``) is an
``OSError`` (``ENOSPC``), as every other write of the sweep.

Only auvsim's database is read, written or removed: it is created under a temporary name with
its signature (the header's ``application_id``, :data:`APPLICATION_ID`, and the journal's id in
its table ``journal``), then linked into place; a file under the name without them is someone
else's, a refusal. SQLite's side files (``cases.sqlite-wal``, ``-shm``) are the database's: a file
under those names is accepted only beside auvsim's database and only with SQLite's own header
(SQLite would otherwise take it over); a rollback journal ``cases.sqlite-journal`` is never
auvsim's (the database is in WAL mode from its creation) and is refused. 0.2's log is read
(never appended to) when its signature line names this journal.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import sqlite3
import struct
import zlib
from pathlib import Path

import numpy as np

from ...results.runfile import new_temp
from .sidefiles import journal_error, read_head

DB = "cases.sqlite"  # in the journal: the summary-only cases, one row each
SIDE = ("-wal", "-shm")  # SQLite's files beside it (WAL mode)
ROLLBACK = "-journal"  # SQLite's rollback journal beside it: never made (WAL from the start), never anyone's to take
APPLICATION_ID = 0x61757673  # "auvs", in the database header (bytes 68-71), as PRAGMA application_id
SQLITE_HEADER = b"SQLite format 3\x00"
WAL_MAGIC = (0x377F0682, 0x377F0683)  # the first 4 bytes of a -wal file (big-endian)
SHM_VERSION = 3007000  # the first 4 bytes of a -shm file (native order)
INSERT = "INSERT OR IGNORE INTO cases (key, row, error, summary) VALUES (?, ?, ?, ?)"
SCHEMA = (
    "CREATE TABLE journal (id TEXT NOT NULL)",
    "CREATE TABLE cases (n INTEGER PRIMARY KEY, key TEXT NOT NULL UNIQUE, row BLOB NOT NULL, "
    "error TEXT NOT NULL, summary TEXT)",
)
LOG = "cases.log"  # auvsim 0.2's log, read on --resume
LOG_SIGNATURE = b"auvsim sweep journal log 1\n"
RECORD = struct.Struct("<4sII")  # a 0.2 log record's head: magic, length of the payload, its CRC-32
RECORD_MAGIC = b"AVR1"


def is_log_name(name: str) -> bool:
    """Whether ``name`` is one the log writes in the journal folder (the database, its side and
    temporary files, 0.2's log and its temporary file)."""
    return name in (DB, LOG, DB + ROLLBACK, *(DB + s for s in SIDE)) or name.startswith((f".{DB}.tmp", f".{LOG}.tmp"))


def check_log(journal: Path, names: list[str], jid) -> None:
    """Refuse an auvsim journal whose log is not auvsim's (``OutputError``): its database, its
    database's side files, or 0.2's log."""
    if DB + ROLLBACK in names:  # SQLite would play it back into the database, then remove it
        raise journal_error(journal / (DB + ROLLBACK), "is not a file auvsim writes in the sweep's journal")
    for s in SIDE:  # first: the database is read with them
        if DB + s in names and not (DB in names and _side_is_sqlites(journal / (DB + s))):
            raise journal_error(journal / (DB + s), "is not the file SQLite writes beside the journal's database")
    if DB in names and not _db_is_ours(journal / DB, jid):
        raise journal_error(journal / DB, "is not the database auvsim writes in the sweep's journal")
    if LOG in names and not _legacy_is_ours(journal / LOG, jid):
        raise journal_error(journal / LOG, "is not the log auvsim writes in the sweep's journal")


class CaseLog:
    """The log of the journal ``journal`` (a :class:`.journal.Journal`)."""

    def __init__(self, journal):
        self.journal = journal
        self._con: sqlite3.Connection | None = None
        self._holds = False  # a case was read from the log or written to it

    @property
    def path(self) -> Path:
        return self.journal.path / DB

    def owns(self, p: Path) -> bool:
        """Whether ``p``, a file of the folder under a name of the log, is this journal's."""
        if p.name == DB:
            return _db_is_ours(p, self.journal.id)
        if p.name == LOG:
            return _legacy_is_ours(p, self.journal.id)
        return p.name in (DB + s for s in SIDE) and _side_is_sqlites(p) and _db_is_ours(self.path, self.journal.id)

    def owns_temp(self, p: Path) -> bool:
        """A temporary database of this journal a kill left (created with the signature first)."""
        if p.name.startswith(f".{LOG}.tmp-"):  # 0.2's log being made
            return (read_head(p, 64) or b"").startswith(_legacy_head(self.journal.id))
        return p.name.startswith(f".{DB}.tmp-") and _signed(read_head(p, 100))

    def holds_cases(self) -> bool:
        return self._holds

    def cleared(self) -> None:
        self._holds = False

    def records(self):
        """The journal's summary-only cases, in the order they finished, as ``(key, row bytes,
        error, summary)``: 0.2's log first (where a sweep of that version left one), then the
        database (read as they come: 200,000 cases are never in memory at once)."""
        for key, row, text in self._legacy_records():
            rest = json.loads(text.decode("utf-8"))
            self._holds = True
            yield key, row, rest["error"], rest["summary"]
        if not os.path.lexists(self.path):
            return
        self._open()
        size = self.journal.dtype.itemsize
        try:
            for key, row, error, summary in self._con.execute("SELECT key, row, error, summary FROM cases ORDER BY n"):
                if not isinstance(row, bytes) or len(row) != size:
                    raise sqlite3.DatabaseError(f"the row of case {key!r} is {len(row)} bytes, not {size}")
                self._holds = True
                yield key, row, error, None if summary is None else json.loads(summary)
        except sqlite3.DatabaseError as exc:
            from ...results.runfile import ResultsError

            self.close()
            raise ResultsError(
                f"{self.path}: the sweep's journal cannot be read ({exc}); move it away to run its cases again"
            ) from None

    def _open(self) -> None:
        """Open the database for appending: a new one (created under a temporary name with its
        signature and schema, then linked into place) or this journal's."""
        p = self.path
        if self._con is not None:
            return
        if not os.path.lexists(p):
            self._create(p)
        rollback = p.with_name(p.name + ROLLBACK)
        if os.path.lexists(rollback):
            raise journal_error(rollback, "is not a file auvsim writes in the sweep's journal")
        for s in SIDE:
            side = p.with_name(p.name + s)
            if os.path.lexists(side) and not _side_is_sqlites(side):
                raise journal_error(side, "is not the file SQLite writes beside the journal's database")
        if not _db_is_ours(p, self.journal.id):
            raise journal_error(p, "is not the database auvsim writes there")
        try:
            # autocommit: each INSERT its own transaction. Not bound to the opening thread: a tune's
            # trial opens its sweep's journal in the trial's thread, and the thread that runs every
            # trial's cases writes the results (auvsim.app.tune.trials); one thread at a time uses it
            con = sqlite3.connect(p, isolation_level=None, check_same_thread=False)
        except sqlite3.Error as exc:
            raise _os_error(exc, p) from None
        try:
            con.execute("PRAGMA synchronous=NORMAL")
        except sqlite3.Error as exc:
            con.close()
            raise _os_error(exc, p) from None
        self._con = con

    def _create(self, p: Path) -> None:
        tmp = new_temp(p)
        try:
            con = sqlite3.connect(tmp.path, isolation_level=None)
            try:
                con.execute("PRAGMA journal_mode=MEMORY")  # while it is made: no side file of the temporary one
                con.execute(f"PRAGMA application_id={APPLICATION_ID}")
                con.execute("BEGIN")
                for statement in SCHEMA:
                    con.execute(statement)
                con.execute("INSERT INTO journal (id) VALUES (?)", (self.journal.id,))
                con.execute("COMMIT")
                con.execute("PRAGMA journal_mode=WAL")  # in the header: WAL from the start, no rollback journal ever
            except sqlite3.Error as exc:
                raise _os_error(exc, p) from None
            finally:
                con.close()
            _publish(tmp, p)
        finally:
            tmp.remove()

    def close(self) -> None:
        """Close the database (SQLite then folds its WAL into it and removes its side files)."""
        if self._con is not None:
            con, self._con = self._con, None
            with contextlib.suppress(sqlite3.Error):
                con.close()

    def append(self, key: str, row: bytes, error: str, summary) -> tuple:
        """Commit one case's row; returns the case as the log holds it (what the output then
        gets, as a resume would read it back)."""
        text = None if summary is None else json.dumps(summary, default=_plain)
        self._open()
        self._insert((key, row, error, text))
        self._holds = True
        return key, row, error, None if text is None else json.loads(text)

    def _insert(self, values: tuple) -> None:
        try:
            self._con.execute(INSERT, values)
        except sqlite3.Error as exc:  # a full disk: the transaction is rolled back, nothing of it is left
            raise _os_error(exc, self.path) from None

    def _legacy_records(self):
        """The whole records of 0.2's log of this journal, in order, as ``(key, row bytes, JSON
        bytes)``; a record cut short or damaged (a kill while it was written) ends it there."""
        p = self.journal.path / LOG
        head = _legacy_head(self.journal.id)
        try:
            fh = open(p, "rb", buffering=1 << 20)  # noqa: SIM115 - closed below
        except (FileNotFoundError, NotADirectoryError):
            return
        with fh:
            if not _legacy_is_ours(p, self.journal.id) or fh.read(len(head)) != head:
                return
            while True:
                rec = fh.read(RECORD.size)
                if len(rec) < RECORD.size:
                    return
                magic, length, crc = RECORD.unpack(rec)
                payload = fh.read(length)
                if magic != RECORD_MAGIC or len(payload) != length or zlib.crc32(payload) != crc:
                    return
                try:
                    (klen,) = struct.unpack_from("<B", payload, 0)
                    key = payload[1 : 1 + klen].decode("ascii")
                    (rlen,) = struct.unpack_from("<I", payload, 1 + klen)
                except (struct.error, UnicodeDecodeError):
                    return
                row = payload[5 + klen : 5 + klen + rlen]
                if rlen != self.journal.dtype.itemsize or len(row) != rlen:
                    return
                yield key, row, payload[5 + klen + rlen :]


def _signed(head: bytes | None) -> bool:
    """Whether a file's first 100 bytes are an SQLite header with auvsim's application id."""
    return (
        head is not None
        and len(head) >= 72
        and head.startswith(SQLITE_HEADER)
        and head[68:72] == struct.pack(">I", APPLICATION_ID)
    )


def _db_is_ours(p: Path, jid) -> bool:
    """The journal's database: signed, and its table ``journal`` names ``jid``. Read without
    writing anything: as an immutable file when it has no WAL beside it (a closed database is
    whole), else read-only with its WAL (after a kill, or a checkpoint a full disk cut short,
    the database alone may not be whole)."""
    sides = [p.with_name(p.name + s) for s in SIDE]
    if not _signed(read_head(p, 100)) or any(os.path.lexists(q) and not _side_is_sqlites(q) for q in sides):
        return False
    how = "mode=ro" if os.path.lexists(p.with_name(p.name + "-wal")) else "immutable=1"
    try:
        con = sqlite3.connect(f"{p.absolute().as_uri()}?{how}", uri=True)
        try:
            got = con.execute("SELECT id FROM journal").fetchall()
        finally:
            con.close()
    except sqlite3.Error:
        return False
    return got == [(jid,)]


def _side_is_sqlites(p: Path) -> bool:
    """Whether ``p`` (``-wal`` or ``-shm``) is empty or starts as SQLite writes that file."""
    head = read_head(p, 4)
    if head is None:
        return False
    if len(head) < 4:
        return head == b""
    if p.name.endswith("-wal"):
        return struct.unpack(">I", head)[0] in WAL_MAGIC
    return struct.unpack("=I", head)[0] in (SHM_VERSION, 0)


def _legacy_head(jid) -> bytes:
    return LOG_SIGNATURE + f"journal {jid}\n".encode()


def _legacy_is_ours(p: Path, jid) -> bool:
    head = _legacy_head(jid)
    return read_head(p, len(head)) == head


def _os_error(exc: sqlite3.Error, p: Path) -> OSError:
    """An SQLite error as the ``OSError`` every other failed write of the sweep is: a full disk
    (``SQLITE_FULL``) as ``ENOSPC``, anything else as ``EIO`` with SQLite's message."""
    code = getattr(exc, "sqlite_errorcode", 0) & 0xFF
    if code == sqlite3.SQLITE_FULL:
        return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(p))
    return OSError(errno.EIO, f"the sweep's journal database: {exc}", str(p))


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
