"""The sweep's results file: one row per case in a table, each case's data in a group,
and a journal beside it.

A summary-only case with a summary has no group: its whole summary is a record of the table
``cases_summary`` (the case key, then one field per figure of the summary: ``f8``, ``i8``, ``?``
or variable-length UTF-8 text, units in its ``field_units``), written a batch at a time. Its
cases are those of ``cases`` that have a summary, in the same order. A case without a summary (an
error case), or whose summary does not fit the table's fields, keeps a group (its row and error
as attributes, its summary as the attributes of ``summary``), as every summary-only case had up to
auvsim 0.2: 39 attributes written one by one cost the parent about 1.3 ms a case, a fifth of
the CPU of a short case on two cores (issue 24, item 3); a record of the table costs a few
microseconds. :func:`auvsim.results.readers.case_summaries` reads both layouts.

Crash safety: each finished case is first written to the journal folder beside the output
(``OUT.h5.journal/``), then added to the output file. A case with its trajectories is one small
HDF5 file of the journal (``c<key>.h5``, written under a temporary name and renamed), copied into
the output, which is flushed. A summary-only case is one record appended to the journal's log
(``cases.log``: length, CRC-32 and the row, error and summary, written with one ``os.write``, so
in the kernel's hands when the call returns; a record cut short by a kill is detected and
dropped), and its rows reach the output in batches (written as the next case comes once
:data:`BATCH_CASES` cases wait or :data:`BATCH_S` seconds passed, and at the close), each with one
flush: the output is only trusted once its writer closed it, so a batch not yet written loses
nothing. While the output is open for writing, a
marker (``OUT.h5.journal/writing``) says so; closing the output removes it. HDF5 is not safe
against a kill between flushes: its metadata cache may have written part of a change (CI
measured a killed sweep's output that opened, then failed with "addr overflow": links past the
end of allocation its superblock records). So ``--resume`` trusts an output only when its writer
closed it: one with the marker left, or one that fails to read, is moved to
``OUT.h5.unreadable`` and rebuilt from the journal, which holds every finished case. Then only
the missing cases run. The journal is removed when the sweep completes.

Only auvsim's own files are ever replaced or removed (docs/robustness.md, "Side files"): the
journal's manifest names the folder auvsim's (``auvsim_journal``, a random ``journal_id``, and
whether auvsim made the folder); the marker and the log start with a signature line (the log's
also names the journal id); a case file carries the signature, the journal id and its key in its
HDF5 user block (the first 512 bytes, which HDF5 leaves to the user). A file of the folder
without them (someone else's) is never imported, replaced or removed, and a name auvsim needs
that holds someone else's file is a refusal (``OutputError``, exit 2).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import secrets
import stat
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...results.readers import SUMMARY_TABLE
from ...results.runfile import MANIFEST, journal_path, new_temp, read_manifest, replace_with_temp
from .inputs import InputFile, changed_inputs, inputs_json, write_inputs
from .spec import OFFSET_KEY, Case, SweepSpec

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
WRITING = "writing"  # in the journal while the output is open for writing (left behind by a kill)
LOG = "cases.log"  # in the journal: the summary-only cases, one record each
MARKER_SIGNATURE = b"auvsim sweep journal: the output is open for writing\n"
LOG_SIGNATURE = b"auvsim sweep journal log 1\n"
CASE_SIGNATURE = b"auvsim sweep journal case 1\n"
USERBLOCK = 512  # bytes before a journal case file's HDF5 superblock: its signature
RECORD = struct.Struct("<4sII")  # a log record's head: magic, length of the payload, its CRC-32
RECORD_MAGIC = b"AVR1"
TABLE_CHUNK = 256  # records per chunk of the tables (cases, cases_summary)
BATCH_CASES = 64  # summary-only rows reach the output at least this often ...
BATCH_S = 1.0  # ... and at least this often (seconds)
IMPORT_BATCH = 1024  # a resume imports the log's cases into the output this many at a time
_KEY = re.compile(r"\Ac[0-9a-f]{16}\Z")
_LEGACY_MARKER = re.compile(rb"\A[0-9]{1,12}\n\Z")  # auvsim 0.2.0's marker: the writer's pid
# what h5py raises on a damaged file: OSError on open; on reading, RuntimeError ("addr overflow"),
# KeyError ("len not positive after adjustment for EOA"), ValueError
DAMAGED = (OSError, RuntimeError, KeyError, ValueError)
ROW_FIGURES = (
    "settling_time_s",
    "iae_m_s",
    "closed_loop_cost",
    "max_abs_beta_rad",
    "tv_beta_rad",
    "min_altitude_m",
    "max_abs_theta_rad",
    "backward_duration_s",
    "state_bound_violation_max",
    "solve_time_median_ms",
    "step_time_median_ms",
    "step_time_p95_ms",
    "oscillation_rad",
    "nees_mean_transient",
    "nees_mean_cruise",
)


def row_dtype(spec: SweepSpec, axis_values: dict[str, list]) -> np.dtype:
    """The table's row: the case key, one field per axis, the repetition, and the summary figures."""
    fields = [("key", "S17")]
    for k, vals in axis_values.items():
        if all(isinstance(v, bool) for v in vals):
            fields.append((k, "?"))
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            fields.append((k, "f8"))
        else:
            fields.append((k, "S64"))
    fields += [("rep", "i4"), ("seed", "i8"), ("refined", "?"), ("verdict", "S24"), ("headed_backward", "?")]
    fields += [(f, "f8") for f in ROW_FIGURES]
    fields += [("qp_failures", "i8"), ("wall_time_s", "f8"), ("error", "S256")]
    return np.dtype(fields)


@dataclass
class Row:
    """One finished case: its verdict, its summary (``None`` for an error case), the error text."""

    case: Case
    verdict: str
    summary: dict | None
    error: str
    wall_time_s: float


@dataclass
class SweepState:
    """A sweep's spec and its finished cases, by case key."""

    spec: SweepSpec
    rows: dict[str, Row] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)  # what the user should know (a rebuilt output)


class SweepFile:
    """The output file and its journal; only the parent process touches them."""

    def __init__(
        self,
        path: Path,
        spec: SweepSpec,
        summary_only: bool,
        attrs: dict,
        dtype: np.dtype,
        inputs: list[InputFile] = (),
    ):
        self.path, self.spec, self.summary_only, self.dtype = path, spec, summary_only, dtype
        self.journal = journal_path(path)
        self.attrs = dict(attrs, inputs_json=inputs_json(inputs))
        self.inputs = list(inputs)
        self.f = None
        self.rebuilt_note = ""  # set when --resume rebuilt the output from the journal
        self.journal_id: str | None = None  # the journal folder's id (its manifest), once known
        self.made_folder = True  # auvsim made the journal folder (else it adopted one: never removed)
        self._log_fd: int | None = None
        self._log_end = 0  # the end of the log's last whole record
        self._pending: list[tuple] = []  # summary-only cases journaled, not yet in the output
        self._last_batch = time.monotonic()
        self._wrote_output = False  # the output under ``path`` is this process' (created or opened r+)

    # the journal folder and its own files
    def _take_journal(self) -> None:
        """Make sure the journal folder is auvsim's (creating it when absent) and learn its id: a
        folder with an auvsim manifest keeps its id; an absent one is made; a folder without a
        manifest is adopted only when it holds none of the journal's names (:func:`check_journal`)."""
        manifest = read_manifest(self.journal) if self.journal.is_dir() and not self.journal.is_symlink() else None
        if manifest is not None:
            jid = manifest.get("journal_id")
            self.journal_id = jid if isinstance(jid, str) and re.fullmatch(r"[0-9a-f]{16}", jid) else None
            self.made_folder = bool(manifest.get("made_folder", True))  # 0.2.0's journals: made by auvsim
        else:
            check_journal(self.path)
            try:
                os.mkdir(self.journal)
                self.made_folder = True
            except FileExistsError:
                check_journal(self.path)  # made meanwhile by someone else: adopted only as check_journal allows
                self.made_folder = False
            self.journal_id = None
        if self.journal_id is None:
            self.journal_id = secrets.token_hex(8)

    def _write_manifest(self) -> None:
        """What identifies this sweep and its journal folder (for a resume without the output)."""
        data = {"auvsim_journal": 1, "journal_id": self.journal_id, "made_folder": self.made_folder}
        data.update({k: self.attrs[k] for k in ("sweep_spec", "scenario_yaml", "inputs_json")})
        data["summary_only"] = bool(self.attrs.get("summary_only", False))
        tmp = new_temp(self.journal / MANIFEST)
        try:
            with open(tmp.path, "w", encoding="utf-8") as fh:
                fh.write(json.dumps(data))
            if not tmp.is_ours():
                raise _journal_error(tmp.path, "was replaced while auvsim wrote it")
            os.replace(tmp.path, self.journal / MANIFEST)
        finally:
            tmp.remove()

    def _mark(self) -> None:
        """Write the marker: the output is open for writing (a kill from here until :meth:`close`
        leaves it). Created exclusively; an existing one must be auvsim's."""
        p = self.journal / WRITING
        data = MARKER_SIGNATURE + f"pid {os.getpid()}\n".encode()
        try:
            fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        except FileExistsError:
            if not is_marker(p):
                raise _journal_error(p, "is not the marker auvsim writes there") from None
            fd = os.open(p, os.O_WRONLY | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC)
        try:
            os.write(fd, data)
        finally:
            os.close(fd)

    def _unmark(self) -> None:
        """Remove the journal's marker (the output is closed, or gone)."""
        p = self.journal / WRITING
        if is_marker(p):
            with contextlib.suppress(FileNotFoundError, NotADirectoryError):
                p.unlink()

    # creation / resume
    def create(self, clear_journal: bool = True):
        """Write a new, empty output file (under a temporary name, renamed) and open it; empty the
        journal (unless ``clear_journal``) and write its manifest. Every write goes through
        :mod:`auvsim.results.h5io` (a full disk is an ``OSError``, never a crash)."""
        from ...results import h5io

        self._take_journal()
        tmp = new_temp(self.path)
        try:
            with h5io.writing(tmp.path) as f:
                f.attrs["kind"] = "sweep"
                for k, v in self.attrs.items():
                    f.attrs[k] = v
                f.attrs["complete"] = False
                f.create_group("cases_data")
                d = f.create_dataset("cases", shape=(0,), maxshape=(None,), dtype=self.dtype, chunks=(TABLE_CHUNK,))
                d.attrs["units"] = "per field: see the attribute 'field_units'"
                d.attrs["field_units"] = json.dumps(field_units(self.dtype))
                d.make_scale("cases")  # netCDF-4 readers (h5netcdf) see a dimension, not an unlabelled array
                write_inputs(f, self.inputs)
            replace_with_temp(tmp, self.path)
            self._wrote_output = True
        finally:
            tmp.remove()
        if clear_journal:
            self._clear_journal()
        self._write_manifest()
        self.f = self._open_for_writing()

    def _open_for_writing(self):
        """The output opened ``r+``, with the journal's marker written first (a kill from here
        until :meth:`close` leaves the marker)."""
        from ...results import h5io

        self._mark()
        return h5io.open_write(self.path, "r+")

    def resume(self) -> set[str]:
        """Open an existing sweep file for more cases; repair it from the journal. Returns done keys.
        An output its writer did not close (the marker is left) or that fails to read is moved to
        ``.unreadable`` and created again from the journal."""
        self._check_resumable()
        unclosed = is_marker(self.journal / WRITING)
        keys = None if unclosed else self._open_existing()
        if keys is None:
            self._check_manifest()
            aside = self._set_aside()
            why = "was not closed by its writer" if unclosed else "cannot be read"
            self.rebuilt_note = f"{self.path}: {why} (a kill?); rebuilt from {self.journal}, the old file is {aside}"
            self.create(clear_journal=False)
            keys = set()
        return self._import_journal(keys)

    def _set_aside(self) -> Path:
        """Move the untrusted output to ``NAME.unreadable`` (or ``NAME.unreadable.2``, ...: an
        existing file of those names, an earlier one set aside or anyone's, is never replaced)."""
        from ...results.runfile import OutputError

        for n in range(1, 100):
            aside = self.path.with_name(self.path.name + ".unreadable" + ("" if n == 1 else f".{n}"))
            try:
                os.link(self.path, aside)  # never replaces
            except FileExistsError:
                continue
            except OSError:  # a file system without hard links
                if os.path.lexists(aside):
                    continue
                os.rename(self.path, aside)
                return aside
            os.unlink(self.path)
            return aside
        raise OutputError(
            f"{self.path}: cannot be set aside: {self.path.name}.unreadable and .unreadable.2 to .99 "
            "exist beside it; remove some"
        )

    def _open_existing(self) -> set[str] | None:
        """Open a closed output ``r+`` and drop its incomplete rows; its keys, or ``None`` if it is
        damaged. A file of another kind or another sweep is refused (``ResultsError``)."""
        from ...results import h5io
        from ...results.runfile import ResultsError

        self._take_journal()
        try:
            f = self._open_for_writing()
        except OSError:
            return None
        try:
            if f.attrs.get("kind") != "sweep":
                raise ResultsError(f"{self.path}: not an auvsim sweep file; cannot --resume it")
            self._check_same_sweep(dict(f.attrs), self.path)
            keys = self._drop_bad_rows(f, {k.decode() for k in f["cases"]["key"]})
        except DAMAGED:
            with contextlib.suppress(*DAMAGED):
                h5io.close(f)
            return None
        except BaseException:
            with contextlib.suppress(OSError):
                h5io.close(f)
            self._unmark()
            raise
        self.f = f
        self._wrote_output = True
        self._write_manifest()
        return keys

    def resume_from_journal(self) -> set[str] | None:
        """The output is gone (removed after a full disk) but its journal is here: check the
        journal's manifest against this sweep, create the output again and import the journal.
        ``None`` if there is no manifest (nothing to resume from)."""
        if not self._check_manifest():
            return None
        self.create(clear_journal=False)
        return self._import_journal(set())

    def _check_manifest(self) -> bool:
        """Refuse a journal written by another sweep (``ResultsError``); ``False`` if it has no
        manifest."""
        from ...results.runfile import ResultsError

        try:
            manifest = json.loads((self.journal / MANIFEST).read_text(encoding="utf-8"))
        except FileNotFoundError:
            return False
        except (OSError, ValueError) as exc:
            raise ResultsError(f"{self.journal / MANIFEST}: unreadable ({exc}); cannot --resume") from None
        if not isinstance(manifest, dict):
            raise ResultsError(f"{self.journal / MANIFEST}: not the manifest of an auvsim journal; cannot --resume")
        self._check_same_sweep(manifest, self.journal / MANIFEST)
        return True

    def _import_journal(self, keys: set[str]) -> set[str]:
        """Copy the journal's cases that the output lacks into it (the log's records in their
        order, then the case files auvsim wrote, by name); returns every key it holds."""
        import h5py

        for key, row, text in self._log_records():
            if key not in keys:
                rest = json.loads(text.decode("utf-8"))
                self._pending.append((key, row, rest["error"], rest["summary"]))
                keys.add(key)
                if len(self._pending) >= IMPORT_BATCH:
                    self._write_batch()
        self._write_batch()
        for p in sorted(self.journal.glob("c*.h5")):
            k = p.stem
            if k not in keys and self._is_case_file(p):
                with h5py.File(p, "r") as src:
                    self._copy_in(src, k)
                keys.add(k)
        _flush(self.f)
        return keys

    def _check_same_sweep(self, stored: dict, where: Path) -> None:
        """Refuse to resume a sweep whose scenario, axes or input files changed since it began."""
        from ...results.runfile import ResultsError

        if (
            stored.get("sweep_spec") != self.attrs["sweep_spec"]
            or stored.get("scenario_yaml") != self.attrs["scenario_yaml"]
        ):
            raise ResultsError(
                f"{where}: was written by a different sweep (scenario or axes differ); "
                "cannot --resume it (use --force to start again)"
            )
        if "summary_only" in stored and bool(stored["summary_only"]) != bool(self.attrs["summary_only"]):
            began = "with" if bool(stored["summary_only"]) else "without"
            raise ResultsError(
                f"{where}: the sweep began {began} --summary-only; resume it {began} it (its cases "
                "must all keep or all lack their trajectories), or use --force to start again"
            )
        changed = changed_inputs(stored.get("inputs_json"), self.inputs)
        if changed:
            raise ResultsError(
                f"{where}: the sweep's input files changed since it began ({'; '.join(changed)}); "
                "cannot --resume it (restore them, or use --force to start again)"
            )

    def _check_resumable(self) -> None:
        """Only an HDF5 file with this sweep's journal beside it may be repaired (renamed to
        ``.unreadable``) when it cannot be opened: anything else is refused untouched."""
        from ...results.runfile import ResultsError

        with open(self.path, "rb") as fh:
            head = fh.read(8)
        journal_ok = self.journal.is_dir() and not self.journal.is_symlink() and read_manifest(self.journal) is not None
        if head != HDF5_SIGNATURE and not (journal_ok and head.strip(b"\0") == b""):
            raise ResultsError(f"{self.path}: not an auvsim sweep file (not HDF5); cannot --resume it")
        try:
            import h5py

            with h5py.File(self.path, "r") as f:
                kind = f.attrs.get("kind")
        except DAMAGED:  # cut short while being written: repairable only from our journal
            if not journal_ok:
                raise ResultsError(
                    f"{self.path}: cannot be read and has no journal beside it; cannot --resume it"
                ) from None
            return
        if kind != "sweep":
            raise ResultsError(f"{self.path}: not an auvsim sweep file; cannot --resume it")

    # which files of the journal are auvsim's
    def _is_case_file(self, p: Path) -> bool:
        """A case file of this journal: signed in its user block with this journal's id and its own
        key, or a case file of auvsim 0.2.0 (unsigned: its one group ``case`` holds a row whose key
        is the file's name)."""
        head = _read_head(p, USERBLOCK)
        if head is None:
            return False
        if head.startswith(CASE_SIGNATURE):
            return head[len(CASE_SIGNATURE) :].split(b"\0", 1)[0] == self._case_tag(p.name.split(".", 1)[0].lstrip("."))
        return bool(_KEY.match(p.stem)) and p.suffix == ".h5" and self._legacy_case(p)

    def _case_tag(self, key: str) -> bytes:
        return f"journal {self.journal_id}\nkey {key}\n".encode()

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

    def _clear_journal(self) -> None:
        """Remove the journal's files that auvsim wrote (case files of this journal, its temporary
        files, the log, the marker), never anyone else's, never through a link."""
        j = self.journal
        if j.is_symlink() or not j.is_dir():
            return
        self._close_log()
        for p in j.iterdir():
            name = p.name
            if name == LOG:
                ours = self._log_is_ours(p)
            elif name == WRITING:
                ours = is_marker(p)
            elif name.startswith(".") and ".tmp-" in name:  # auvsim's temporary files (a kill left them)
                ours = self._temp_is_ours(p)
            elif name.startswith("c") and name.endswith(".h5"):
                ours = self._is_case_file(p)
            else:
                ours = False
            if ours:
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()
        self._log_end = 0

    def _temp_is_ours(self, p: Path) -> bool:
        """A temporary file of this journal a kill left: a case file being written (signed in its
        user block) or the manifest being written."""
        head = _read_head(p, USERBLOCK)
        if head is None:
            return False
        if head.startswith(CASE_SIGNATURE):
            return self._case_tag(p.name[1:].split(".", 1)[0]) == head[len(CASE_SIGNATURE) :].split(b"\0", 1)[0]
        if p.name.startswith(f".{MANIFEST}.tmp-"):
            return head.startswith(b'{"auvsim_journal": 1, "journal_id": "' + (self.journal_id or "").encode())
        if p.name.startswith(f".{LOG}.tmp-"):
            return head.startswith(self._log_head())
        return False

    def _remove_journal(self) -> None:
        """The sweep is complete: remove auvsim's files of the journal, then the folder if auvsim
        made it and nothing else is in it (files someone else put there are left, with the folder)."""
        j = self.journal
        if j.is_symlink() or not j.is_dir():
            return
        self._clear_journal()
        with contextlib.suppress(OSError):
            if read_manifest(j) is not None:
                (j / MANIFEST).unlink()
        if self.made_folder:
            with contextlib.suppress(OSError):  # files auvsim did not write: left alone, with the folder
                j.rmdir()

    def _journal_holds_cases(self) -> bool:
        return self._log_end > len(self._log_head()) or any(self._is_case_file(p) for p in self.journal.glob("c*.h5"))

    # the log of summary-only cases
    def _log_head(self) -> bytes:
        return LOG_SIGNATURE + f"journal {self.journal_id}\n".encode()

    def _log_is_ours(self, p: Path) -> bool:
        head = _read_head(p, len(self._log_head()))
        return head == self._log_head()

    def _log_records(self):
        """The whole records of this journal's log, in order, as ``(key, row bytes, JSON bytes)``
        (read as they come: a log of 200,000 cases is never in memory at once); a record cut short
        or damaged (a kill while it was written) ends the log there. Once exhausted, the end of the
        last whole record is ``self._log_end``."""
        p = self.journal / LOG
        head = self._log_head()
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
                self._log_end = pos
                yield key, row, text
            self._log_end = pos

    def _split(self, payload: bytes) -> tuple:
        (klen,) = struct.unpack_from("<B", payload, 0)
        key = payload[1 : 1 + klen].decode("ascii")
        (rlen,) = struct.unpack_from("<I", payload, 1 + klen)
        start = 5 + klen
        row = payload[start : start + rlen]
        if rlen != self.dtype.itemsize or len(row) != rlen:
            raise ValueError("row size")
        return key, row, payload[start + rlen :]

    def _open_log(self) -> None:
        """Open the log for appending: a new one (exclusively, with its signature line) or this
        journal's, cut back to its last whole record (a kill may have left part of one)."""
        p = self.journal / LOG
        head = self._log_head()
        flags = os.O_WRONLY | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC
        if not os.path.lexists(p):  # a new log appears under its name with its signature line already
            tmp = new_temp(p)
            try:
                with open(tmp.path, "wb", buffering=0) as fh:
                    _write_all(fh.fileno(), head)
                _publish(tmp, p)
            finally:
                tmp.remove()
            self._log_end = len(head)
        if not self._log_is_ours(p):
            raise _journal_error(p, "is not the log auvsim writes there")
        if self._log_end < len(head):
            for _record in self._log_records():
                pass
        fd = os.open(p, flags)
        try:
            if os.fstat(fd).st_size > self._log_end:  # part of a record a kill left: dropped
                os.ftruncate(fd, self._log_end)
        except BaseException:
            os.close(fd)
            raise
        self._log_fd = fd

    def _close_log(self) -> None:
        if self._log_fd is not None:
            fd, self._log_fd = self._log_fd, None
            os.close(fd)

    def _log_case(self, key: str, row: bytes, error: str, summary) -> tuple:
        """Append one case's record to the log; returns the case as the log holds it (what the
        output then gets, as a resume would read it back)."""
        text = json.dumps({"error": error, "summary": summary}, default=_plain).encode("utf-8")
        kb = key.encode("ascii")
        payload = b"".join((struct.pack("<B", len(kb)), kb, struct.pack("<I", len(row)), row, text))
        if self._log_fd is None:
            self._open_log()
        try:
            _write_all(self._log_fd, RECORD.pack(RECORD_MAGIC, len(payload), zlib.crc32(payload)) + payload)
        except OSError:  # a full disk: leave no part of a record behind
            with contextlib.suppress(OSError):
                os.ftruncate(self._log_fd, self._log_end)
            raise
        self._log_end += RECORD.size + len(payload)
        rest = json.loads(text)
        return key, row, rest["error"], rest["summary"]

    def _drop_bad_rows(self, f, keys: set[str]) -> set[str]:
        """Rows without a key or without their case group or summary record (a write cut short) are
        removed, and so are summary records without a row."""
        d = f["cases"]
        rows = d[:]
        summaries = f.get(SUMMARY_TABLE)
        recorded = set() if summaries is None else {k.decode() for k in summaries["key"]}
        cd = f["cases_data"]
        good = np.array([bool(k) and (k.decode() in recorded or k.decode() in cd) for k in rows["key"]], dtype=bool)
        if not good.all():
            kept = rows[good]
            d.resize((kept.shape[0],))
            d[:] = kept
            keys = {k.decode() for k in kept["key"]}
        if recorded - keys:
            table = summaries[:]
            table = table[np.array([k.decode() in keys for k in table["key"]], dtype=bool)]
            summaries.resize((table.shape[0],))
            summaries[:] = table
        return keys

    def rows_from_file(self) -> list[dict]:
        """The rows of the open output file's table, as dicts (text fields decoded)."""
        return [
            {n: (r[n].decode() if isinstance(r[n], bytes) else r[n].item()) for n in self.dtype.names}
            for r in self.f["cases"][:]
        ]

    # adding cases
    def add(self, row_arr: np.ndarray, result: dict):
        """Record one finished case: first in the journal, then in the output file. A failed write
        (a full disk) raises ``OSError``; :meth:`abort` then cleans up. A summary-only case is a
        record of the journal's log and reaches the output with the next batch; a case with its
        trajectories is a journal file, copied into the output, which is flushed."""
        key = result["key"]
        if self.summary_only and result.get("trajectory") is None:
            # the batch due goes first: a failed write (a full disk) then leaves this case out of
            # the journal too, as the sweep counts it
            if self._pending and (len(self._pending) >= BATCH_CASES or time.monotonic() - self._last_batch >= BATCH_S):
                self._write_batch()
            self._pending.append(self._log_case(key, row_arr.tobytes(), result["error"], result["summary"]))
            return
        self._add_case_file(key, row_arr, result)

    def _add_case_file(self, key: str, row_arr: np.ndarray, result: dict) -> None:
        from ...results import h5io

        part = self.journal / f"{key}.h5"
        tmp = new_temp(part)
        try:
            with h5io.writing(tmp.path, userblock_size=USERBLOCK) as j:
                _sign(tmp.path, CASE_SIGNATURE + self._case_tag(key))  # HDF5 never writes its user block
                g = j.create_group("case")
                self._write_case(g, row_arr, result)
            if not tmp.is_ours():
                raise _journal_error(tmp.path, "was replaced while auvsim wrote it")
            if os.path.lexists(part) and not self._is_case_file(part):
                raise _journal_error(
                    part, "holds a file auvsim did not write, under the name of this case's journal file"
                )
            os.replace(tmp.path, part)
        finally:
            tmp.remove()
        try:
            self._copy_case_file(part, key)
        except Exception as exc:
            _raise_write_error(exc, self.f)

    def _copy_case_file(self, part: Path, key: str) -> None:
        import h5py

        with h5py.File(part, "r") as src:
            self._copy_in(src, key)
        _flush(self.f)

    def _write_batch(self) -> None:
        """Write the journaled summary-only cases not yet in the output: a group per case (its row
        and error as attributes, its summary as the attributes of ``summary``, as a copy from a
        journal file made them), the rows at once, one flush."""
        pending = self._pending
        if not pending or self.f is None:
            return
        try:
            _write_cases(self.f, pending, self.dtype)
        except Exception as exc:
            _raise_write_error(exc, self.f)
        pending.clear()
        self._last_batch = time.monotonic()

    def _write_case(self, g, row_arr, result):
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
            from ...results.h5io import put_attrs

            put_attrs(g.create_group("summary"), result["summary"])

    def _copy_in(self, src, key):
        f = self.f
        if key in f["cases_data"]:
            del f["cases_data"][key]
        src.copy(src["case"], f["cases_data"], name=key)
        from ...results.runfile import attach_scales

        attach_scales(f["cases_data"][key])  # the copy's dimension-scale references point into the journal
        row = np.frombuffer(bytes(src["case"].attrs["row"]), dtype=self.dtype)
        d = f["cases"]
        n = d.shape[0]
        d.resize((n + 1,))
        try:
            d.write_direct(row, dest_sel=np.s_[n : n + 1])  # d[n] = row[0], without h5py's field-by-field path
        except BaseException:  # never leave an empty row behind (a kill here is repaired by --resume)
            d.resize((n,))
            raise

    def set_attr(self, name: str, value) -> None:
        """A file attribute of the open output (the sweep's regions, written when it ends)."""
        self.f.attrs[name] = value

    def close(self, complete: bool):
        """Write the last batch, mark the output complete or not and close it; a complete sweep's
        journal is removed (auvsim's files, then the folder if auvsim made it and nothing else is
        in it; never through a link)."""
        from ...results import h5io

        if self.f is not None:
            self._write_batch()
            f, self.f = self.f, None
            try:
                f.attrs["complete"] = complete
            finally:
                h5io.close(f)
            self._unmark()  # closed: trusted by --resume
        self._close_log()
        if complete:
            self._remove_journal()

    def abort(self) -> None:
        """After a failed write (a full disk): close the output without writing more and remove it
        (it may be damaged; every finished case is in the journal, whose manifest lets
        ``--resume`` create it again); remove the journal too if it holds no case."""
        from ...results import h5io

        self._pending.clear()  # in the journal's log
        if self.f is not None:
            f, self.f = self.f, None
            with contextlib.suppress(OSError):
                h5io.close(f)
        self._close_log()
        if self._wrote_output:
            self._wrote_output = False
            with contextlib.suppress(OSError):
                self.path.unlink()
        if self.journal_id is None or not self.journal.is_dir() or self.journal.is_symlink():
            return  # this process never took the journal: nothing of it is touched
        self._unmark()
        if not self._journal_holds_cases():
            self._remove_journal()


def _write_cases(f, pending: list, dtype) -> None:
    """Into the open output ``f``: a group per pending summary-only case (its row and error as
    attributes, its summary as the attributes of ``summary``, as a copy of a journal file made
    them), the rows at once, one flush."""
    from ...results import h5io

    cd = f["cases_data"]
    tabled = _append_summaries(
        f, [(key, summary) for key, _row, error, summary in pending if summary is not None and not error]
    )
    for key, row, error, summary in pending:
        if key in tabled:
            continue
        if key in cd:  # left by a batch that failed part way
            del cd[key]
        g = cd.create_group(key)
        g.attrs["row"] = np.void(row)
        g.attrs["error"] = error
        if summary is not None:
            h5io.put_attrs(g.create_group("summary"), summary)
    d = f["cases"]
    n, k = d.shape[0], len(pending)
    rows = np.frombuffer(b"".join(p[1] for p in pending), dtype=dtype)
    d.resize((n + k,))
    try:
        d.write_direct(rows, dest_sel=np.s_[n : n + k])
    except BaseException:  # never leave empty rows behind
        d.resize((n,))
        raise
    _flush(f)


def _kind(v) -> str | None:
    """The numpy kind of a summary figure's field: ``b`` boolean, ``i`` whole number, ``f`` number,
    ``O`` text; ``None`` for anything else."""
    if isinstance(v, (bool, np.bool_)):
        return "b"
    if isinstance(v, (int, np.integer)):
        return "i"
    if isinstance(v, (float, np.floating)):
        return "f"
    return "O" if isinstance(v, str) else None


def summary_dtype(summary: dict) -> np.dtype | None:
    """The record of :data:`SUMMARY_TABLE` for summaries like ``summary``: the key, then a field per
    figure (numbers ``f8``, whole numbers ``i8``, booleans ``?``, text variable-length UTF-8);
    ``None`` if a figure is none of these."""
    import h5py

    field = {"b": "?", "i": "i8", "f": "f8", "O": h5py.string_dtype()}
    kinds = [_kind(v) for v in summary.values()]
    if None in kinds:
        return None
    return np.dtype([("key", "S17")] + [(k, field[c]) for k, c in zip(summary, kinds)])


def _fits(dtype: np.dtype, summary: dict) -> bool:
    """Whether ``summary`` has exactly the figures of the table's ``dtype``, each of its kind."""
    names = dtype.names[1:]
    return tuple(summary) == names and all(_kind(summary[k]) == dtype[k].kind for k in names)


def _append_summaries(f, items: list[tuple[str, dict]]) -> set[str]:
    """Append the summaries that fit :data:`SUMMARY_TABLE` (made by the first one) as its records;
    returns their keys (the others keep a group)."""
    if not items:
        return set()
    d = f.get(SUMMARY_TABLE)
    if d is None:
        dtype = summary_dtype(items[0][1])
        if dtype is None:
            return set()
        d = f.create_dataset(SUMMARY_TABLE, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(TABLE_CHUNK,))
        d.attrs["units"] = "per field: see the attribute 'field_units'"
        d.attrs["field_units"] = json.dumps(field_units(dtype))
    dtype = d.dtype
    fit = [(k, s) for k, s in items if _fits(dtype, s)]
    if not fit:
        return set()
    rec = np.zeros(len(fit), dtype=dtype)
    rec["key"] = [k.encode() for k, _ in fit]
    for name in dtype.names[1:]:
        rec[name] = [s[name] for _, s in fit]
    n = d.shape[0]
    d.resize((n + len(fit),))
    try:
        d[n:] = rec
    except BaseException:  # never leave empty records behind
        d.resize((n,))
        raise
    return {k for k, _ in fit}


def _flush(f) -> None:
    """Flush the output; a write that failed under it (a full disk, which HDF5 is not told:
    :mod:`auvsim.results.h5io`) is raised here."""
    from ...results import h5io

    f.flush()
    failed = h5io.write_error(f)
    if failed is not None:
        raise failed


def _raise_write_error(exc: Exception, f) -> None:
    """Raise the failed write under the output ``f`` (a full disk: the ``OSError`` its driver
    remembered; h5py may surface it as another type), else ``exc``, in both cases without the
    frames below this one: they hold h5py objects of the output (a group, a dataset, an attribute)
    whose deallocation, after :meth:`SweepFile.abort` has closed the damaged file, segfaulted in
    the garbage collector (measured: a summary-only sweep whose disk filled in a batch)."""
    from ...results import h5io

    failed = h5io.write_error(f)
    for e in (exc, failed, exc.__context__, exc.__cause__):
        if e is not None:
            e.__traceback__ = None
    if failed is None:
        raise exc
    raise failed from None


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


def _sign(path: Path, data: bytes) -> None:
    """Write ``data`` at the start of ``path`` (a journal file's user block)."""
    fd = os.open(path, os.O_WRONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    try:
        os.pwrite(fd, data, 0)
    finally:
        os.close(fd)


def _read_head(p: Path, n: int) -> bytes | None:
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


def is_marker(p: Path) -> bool:
    """Whether ``p`` is the marker auvsim writes in a journal while the output is open (or 0.2.0's)."""
    head = _read_head(p, 256)
    return head is not None and (head.startswith(MARKER_SIGNATURE) or bool(_LEGACY_MARKER.match(head)))


def _journal_error(p: Path, what: str):
    from ...results.runfile import OutputError

    return OutputError(
        f"{p}: {what}; auvsim replaces or removes only its own files (move it away and run the command again)"
    )


# the names auvsim writes in a journal folder (its own, or an adopted empty one)
def _journal_name(name: str) -> bool:
    return (
        name in (MANIFEST, WRITING, LOG)
        or name.startswith("c")
        and name.endswith(".h5")
        or name.startswith(".c")
        and ".tmp" in name
        or name.startswith((f".{MANIFEST}.tmp", f".{LOG}.tmp"))
    )


def check_journal(path: Path) -> None:
    """Refuse an output whose journal (``OUT.journal``) is not auvsim's to use (raises
    ``OutputError``): a regular file, a symbolic link, a device; a folder without an auvsim
    manifest that holds files under the journal's names (someone else's folder: a folder without
    a manifest is used only when none of its names is one auvsim writes there, and then never
    removed); an auvsim journal whose marker or log is not auvsim's."""
    from ...results.runfile import OutputError

    journal = journal_path(path)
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
        raise _journal_error(journal / WRITING, "is not the marker auvsim writes in the sweep's journal")
    if LOG in names:
        jid = manifest.get("journal_id")
        head = _read_head(journal / LOG, 256) or b""
        if not head.startswith(LOG_SIGNATURE + f"journal {jid}\n".encode()):
            raise _journal_error(journal / LOG, "is not the log auvsim writes in the sweep's journal")


def field_units(dtype) -> dict:
    """The unit of every field of the row ``dtype`` ("1" where it has none)."""
    u = {
        "settling_time_s": "s",
        "iae_m_s": "m s",
        "closed_loop_cost": "1",
        "solve_time_median_ms": "ms",
        "step_time_median_ms": "ms",
        "step_time_p95_ms": "ms",
        "max_abs_beta_rad": "rad",
        "tv_beta_rad": "rad",
        "min_altitude_m": "m",
        "max_abs_theta_rad": "rad",
        "backward_duration_s": "s",
        "state_bound_violation_max": "rad or m",
        "wall_time_s": "s",
        OFFSET_KEY: "m",
    }
    return {n: u.get(n, "1") for n in dtype.names}


def make_row(dtype, spec: SweepSpec, case: Case, result: dict) -> np.ndarray:
    """The table row (an array of one ``dtype`` record) of a case and its result."""
    row = np.zeros(1, dtype=dtype)
    r = row[0]
    r["key"] = case.key.encode()
    for k, v in zip(spec.axes, case.values):
        r[k] = str(v).encode()[:64] if dtype[k].kind == "S" else v
    r["rep"], r["seed"], r["refined"] = case.rep, case.seed, case.refined
    s = result["summary"]
    r["error"] = result["error"].encode("utf-8", "replace")[:256]
    r["wall_time_s"] = result["wall_time_s"]
    if s is None:
        r["verdict"] = b"error"
        for f in ROW_FIGURES:
            r[f] = math.nan
        r["qp_failures"] = -1
    else:
        r["verdict"] = s["verdict"].encode()
        r["headed_backward"] = s["headed_backward"] == "yes"
        for f in ROW_FIGURES:
            r[f] = s[f]
        r["qp_failures"] = s["qp_failures"]
    return row
