"""The sweep's results file (HDF5, netCDF-4 readable): one row per case in the table ``cases``,
each case's data in a group of ``cases_data``; written while the sweep runs, each case after the
journal has it (:mod:`.journal`), and rebuilt from the journal by ``--resume``.

A summary-only case with a summary has no group: its summary is a record of ``cases_summary``
(:mod:`.rows`), written a batch at a time (:data:`BATCH_CASES` cases or :data:`BATCH_S` seconds,
and at the close, one flush each): 39 attributes written one by one cost the parent about 1.3 ms
a case, a record a few microseconds (issue 24, item 3). A case without a summary, or whose summary
does not fit the table, keeps a group (its row and error as attributes, its summary as those of
``summary``), as every summary-only case had up to auvsim 0.2; a case with its trajectories is a
copy of its journal file. :func:`auvsim.results.readers.case_summaries` reads both layouts.

HDF5 is not safe against a kill between flushes (CI measured a killed sweep's output that opened,
then failed with "addr overflow"). So the output is trusted only once its writer closed it: while
it is open the journal's marker says so, and ``--resume`` moves an output with the marker left,
or one that fails to read, to ``OUT.h5.unreadable`` and rebuilds it from the journal, which holds
every finished case; then only the missing cases run. The journal is removed when the sweep
completes.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path

import numpy as np

from ...results.readers import SUMMARY_TABLE
from ...results.runfile import new_temp, read_manifest, replace_with_temp
from .inputs import InputFile, changed_inputs, inputs_json, write_inputs
from .journal import Journal
from .rows import field_units, fits, summary_dtype
from .spec import SweepSpec

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
TABLE_CHUNK = 256  # records per chunk of the tables (cases, cases_summary)
BATCH_CASES = 64  # summary-only rows reach the output at least this often ...
BATCH_S = 1.0  # ... and at least this often (seconds)
IMPORT_BATCH = 1024  # a resume imports the log's cases into the output this many at a time
# what h5py raises on a damaged file: OSError on open; on reading, RuntimeError ("addr overflow"),
# KeyError ("len not positive after adjustment for EOA"), ValueError
DAMAGED = (OSError, RuntimeError, KeyError, ValueError)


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
        self.j = Journal(path, dtype)
        self.journal = self.j.path
        self.attrs = dict(attrs, inputs_json=inputs_json(inputs))
        self.inputs = list(inputs)
        self.f = None
        self.rebuilt_note = ""  # set when --resume rebuilt the output from the journal
        self._pending: list[tuple] = []  # summary-only cases journaled, not yet in the output
        self._last_batch = time.monotonic()
        self._wrote_output = False  # the output under ``path`` is this process' (created or opened r+)

    def _write_manifest(self) -> None:
        sweep = {k: self.attrs[k] for k in ("sweep_spec", "scenario_yaml", "inputs_json")}
        sweep["summary_only"] = bool(self.attrs.get("summary_only", False))
        self.j.write_manifest(sweep)

    # creation / resume
    def create(self, clear_journal: bool = True):
        """Write a new, empty output file (under a temporary name, renamed) and open it; empty the
        journal (unless ``clear_journal``) and write its manifest. Every write goes through
        :mod:`auvsim.results.h5io` (a full disk is an ``OSError``, never a crash)."""
        from ...results import h5io

        self.j.take()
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
            self.j.clear()
        self._write_manifest()
        self.f = self._open_for_writing()

    def _open_for_writing(self):
        """The output opened ``r+``, with the journal's marker written first (a kill from here
        until :meth:`close` leaves the marker)."""
        from ...results import h5io

        self.j.mark()
        return h5io.open_write(self.path, "r+")

    def resume(self) -> set[str]:
        """Open an existing sweep file for more cases; repair it from the journal. Returns done keys.
        An output its writer did not close (the marker is left) or that fails to read is moved to
        ``.unreadable`` and created again from the journal."""
        self._check_resumable()
        unclosed = self.j.marked()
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

        self.j.take()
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
            self.j.unmark()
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
        from ...results.runfile import MANIFEST, ResultsError

        try:
            manifest = self.j.manifest()
        except FileNotFoundError:
            return False
        except (OSError, ValueError) as exc:
            raise ResultsError(f"{self.journal / MANIFEST}: unreadable ({exc}); cannot --resume") from None
        if not isinstance(manifest, dict):
            raise ResultsError(f"{self.journal / MANIFEST}: not the manifest of an auvsim journal; cannot --resume")
        self._check_same_sweep(manifest, self.journal / MANIFEST)
        return True

    def _import_journal(self, keys: set[str]) -> set[str]:
        """Copy the journal's cases that the output lacks into it (the log's entries in their
        order, then the case files auvsim wrote, by name); returns every key it holds."""
        import h5py

        for key, row, error, summary in self.j.log.records():
            if key not in keys:
                self._pending.append((key, row, error, summary))
                keys.add(key)
                if len(self._pending) >= IMPORT_BATCH:
                    self._write_batch()
        self._write_batch()
        for k, p in self.j.case_files():
            if k not in keys:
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
        (a full disk) raises ``OSError``; :meth:`abort` then cleans up. A summary-only case is an
        entry of the journal's log and reaches the output with the next batch; a case with its
        trajectories is a journal file, copied into the output, which is flushed."""
        key = result["key"]
        if self.summary_only and result.get("trajectory") is None:
            # the batch due goes first: a failed write (a full disk) then leaves this case out of
            # the journal too, as the sweep counts it
            if self._pending and (len(self._pending) >= BATCH_CASES or time.monotonic() - self._last_batch >= BATCH_S):
                self._write_batch()
            self._pending.append(self.j.log.append(key, row_arr.tobytes(), result["error"], result["summary"]))
            return
        part = self.j.write_case_file(key, row_arr, result)
        import h5py

        try:
            with h5py.File(part, "r") as src:
                self._copy_in(src, key)
            _flush(self.f)
        except Exception as exc:
            _raise_write_error(exc, self.f)

    def _write_batch(self) -> None:
        """Write the journaled summary-only cases not yet in the output (:func:`_write_cases`)."""
        pending = self._pending
        if not pending or self.f is None:
            return
        try:
            _write_cases(self.f, pending, self.dtype)
        except Exception as exc:
            _raise_write_error(exc, self.f)
        pending.clear()
        self._last_batch = time.monotonic()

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
            self.j.unmark()  # closed: trusted by --resume
        self.j.log.close()
        if complete:
            self.j.remove()

    def release(self) -> None:
        """After an error that is not a write's (a journal or an output refused on ``--resume``, a
        Ctrl-C while it was opened): close what is open, change nothing on disk (the marker stays
        where it was, so an output left open is not trusted)."""
        from ...results import h5io

        if self.f is not None:
            f, self.f = self.f, None
            with contextlib.suppress(OSError):
                h5io.close(f)
        self.j.log.close()

    def abort(self) -> None:
        """After a failed write (a full disk): close the output without writing more and remove it
        (it may be damaged; every finished case is in the journal, whose manifest lets
        ``--resume`` create it again); remove the journal too if it holds no case."""
        self._pending.clear()  # in the journal's log
        self.release()
        if self._wrote_output:
            self._wrote_output = False
            with contextlib.suppress(OSError):
                self.path.unlink()
        if not self.j.taken():
            return  # this process never took the journal: nothing of it is touched
        self.j.unmark()
        if not self.j.holds_cases():
            self.j.remove()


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
    fit = [(k, s) for k, s in items if fits(dtype, s)]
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
