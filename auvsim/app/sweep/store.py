"""The sweep's results file: one row per case in a table, each case's data in a group,
and a journal beside it.

Crash safety: each finished case is first written to its own small file in a
journal folder beside the output (``OUT.h5.journal/``, written under a
temporary name and renamed), then added to the output file, which is flushed.
While the output is open for writing, a marker (``OUT.h5.journal/writing``)
says so; closing the output removes it. HDF5 is not safe against a kill
between flushes: its metadata cache may have written part of a change (CI
measured a killed sweep's output that opened, then failed with "addr
overflow": links past the end of allocation its superblock records). So
``--resume`` trusts an output only when its writer closed it: one with the
marker left, or one that fails to read, is moved to ``OUT.h5.unreadable`` and
rebuilt from the journal, which holds every finished case. Then only the
missing cases run. The journal is removed when the sweep completes.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .inputs import InputFile, changed_inputs, inputs_json, write_inputs
from .spec import OFFSET_KEY, Case, SweepSpec

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
MANIFEST = "manifest.json"  # in the journal: what identifies the sweep
WRITING = "writing"  # in the journal while the output is open for writing (left behind by a kill)
# what h5py raises on a damaged file: OSError on open; on reading, RuntimeError ("addr overflow"),
# KeyError ("len not positive after adjustment for EOA"), ValueError
DAMAGED = (OSError, RuntimeError, KeyError, ValueError)
ROW_FIGURES = ("settling_time_s", "iae_m_s", "closed_loop_cost", "max_abs_beta_rad", "tv_beta_rad", "min_altitude_m",
               "max_abs_theta_rad", "backward_duration_s", "state_bound_violation_max", "solve_time_median_ms",
               "step_time_median_ms", "step_time_p95_ms", "oscillation_rad", "nees_mean_transient",
               "nees_mean_cruise")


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

    def __init__(self, path: Path, spec: SweepSpec, summary_only: bool, attrs: dict, dtype: np.dtype,
                 inputs: list[InputFile] = ()):
        self.path, self.spec, self.summary_only, self.dtype = path, spec, summary_only, dtype
        self.journal = path.with_name(path.name + ".journal")
        self.attrs = dict(attrs, inputs_json=inputs_json(inputs))
        self.inputs = list(inputs)
        self.f = None
        self.rebuilt_note = ""  # set when --resume rebuilt the output from the journal

    # creation / resume
    def create(self, clear_journal: bool = True):
        """Write a new, empty output file (under a temporary name, renamed) and open it; empty the
        journal (unless ``clear_journal``) and write its manifest. Every write goes through
        :mod:`auvsim.results.h5io` (a full disk is an ``OSError``, never a crash)."""
        from ...results import h5io

        tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        try:
            with h5io.writing(tmp) as f:
                f.attrs["kind"] = "sweep"
                for k, v in self.attrs.items():
                    f.attrs[k] = v
                f.attrs["complete"] = False
                f.create_group("cases_data")
                d = f.create_dataset("cases", shape=(0,), maxshape=(None,), dtype=self.dtype, chunks=(256,))
                d.attrs["units"] = "per field: see the attribute 'field_units'"
                d.attrs["field_units"] = json.dumps(field_units(self.dtype))
                d.make_scale("cases")  # netCDF-4 readers (h5netcdf) see a dimension, not an unlabelled array
                write_inputs(f, self.inputs)
            os.replace(tmp, self.path)
        finally:
            if tmp.exists():
                tmp.unlink()
        if clear_journal:
            self._clear_journal()
        self.journal.mkdir(exist_ok=True)
        self._write_manifest()
        self.f = self._open_for_writing()

    def _open_for_writing(self):
        """The output opened ``r+``, with the journal's marker written first (a kill from here
        until :meth:`close` leaves the marker)."""
        from ...results import h5io

        (self.journal / WRITING).write_text(f"{os.getpid()}\n", encoding="utf-8")
        return h5io.open_write(self.path, "r+")

    def resume(self) -> set[str]:
        """Open an existing sweep file for more cases; repair it from the journal. Returns done keys.
        An output its writer did not close (the marker is left) or that fails to read is moved to
        ``.unreadable`` and created again from the journal."""
        self._check_resumable()
        unclosed = (self.journal / WRITING).exists()
        keys = None if unclosed else self._open_existing()
        if keys is None:
            self._check_manifest()
            aside = self.path.with_name(self.path.name + ".unreadable")
            why = "was not closed by its writer" if unclosed else "cannot be read"
            os.replace(self.path, aside)
            self.rebuilt_note = f"{self.path}: {why} (a kill?); rebuilt from {self.journal}, the old file is {aside}"
            self.create(clear_journal=False)
            keys = set()
        return self._import_journal(keys)

    def _open_existing(self) -> set[str] | None:
        """Open a closed output ``r+`` and drop its incomplete rows; its keys, or ``None`` if it is
        damaged. A file of another kind or another sweep is refused (``ResultsError``)."""
        from ...results import h5io
        from ...results.runfile import ResultsError

        self.journal.mkdir(exist_ok=True)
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
        self._check_same_sweep(manifest, self.journal / MANIFEST)
        return True

    def _import_journal(self, keys: set[str]) -> set[str]:
        """Copy the journal's cases that the output lacks into it; returns every key it holds."""
        import h5py

        for p in sorted(self.journal.glob("c*.h5")):
            k = p.stem
            if k not in keys:
                with h5py.File(p, "r") as src:
                    self._copy_in(src, k)
                keys.add(k)
        self.f.flush()
        return keys

    def _check_same_sweep(self, stored: dict, where: Path) -> None:
        """Refuse to resume a sweep whose scenario, axes or input files changed since it began."""
        from ...results.runfile import ResultsError

        if stored.get("sweep_spec") != self.attrs["sweep_spec"] or stored.get("scenario_yaml") != self.attrs[
                "scenario_yaml"]:
            raise ResultsError(f"{where}: was written by a different sweep (scenario or axes differ); "
                               "cannot --resume it (use --force to start again)")
        if "summary_only" in stored and bool(stored["summary_only"]) != bool(self.attrs["summary_only"]):
            began = "with" if bool(stored["summary_only"]) else "without"
            raise ResultsError(f"{where}: the sweep began {began} --summary-only; resume it {began} it (its cases "
                               "must all keep or all lack their trajectories), or use --force to start again")
        changed = changed_inputs(stored.get("inputs_json"), self.inputs)
        if changed:
            raise ResultsError(f"{where}: the sweep's input files changed since it began ({'; '.join(changed)}); "
                               "cannot --resume it (restore them, or use --force to start again)")

    def _write_manifest(self) -> None:
        """What identifies this sweep, beside its journal (for a resume without the output)."""
        data = {k: self.attrs[k] for k in ("sweep_spec", "scenario_yaml", "inputs_json")}
        data["summary_only"] = bool(self.attrs.get("summary_only", False))
        tmp = self.journal / f".{MANIFEST}.tmp"
        try:
            tmp.write_text(json.dumps(data), encoding="utf-8")
            os.replace(tmp, self.journal / MANIFEST)
        finally:
            if tmp.exists():
                tmp.unlink()

    def _check_resumable(self) -> None:
        """Only an HDF5 file with this sweep's journal beside it may be repaired (renamed to
        ``.unreadable``) when it cannot be opened: anything else is refused untouched."""
        from ...results.runfile import ResultsError

        with open(self.path, "rb") as fh:
            head = fh.read(8)
        journal_ok = self.journal.is_dir() and not self.journal.is_symlink()
        if head != HDF5_SIGNATURE and not (journal_ok and head.strip(b"\0") == b""):
            raise ResultsError(f"{self.path}: not an auvsim sweep file (not HDF5); cannot --resume it")
        try:
            import h5py

            with h5py.File(self.path, "r") as f:
                kind = f.attrs.get("kind")
        except DAMAGED:  # cut short while being written: repairable only from our journal
            if not journal_ok:
                raise ResultsError(f"{self.path}: cannot be read and has no journal beside it; cannot --resume "
                                   "it") from None
            return
        if kind != "sweep":
            raise ResultsError(f"{self.path}: not an auvsim sweep file; cannot --resume it")

    def _clear_journal(self) -> None:
        """Remove the journal's case files (only the names auvsim writes), never through a link."""
        j = self.journal
        if j.is_symlink() or not j.is_dir():
            return
        for p in j.iterdir():
            if (p.name.startswith("c") and p.suffix == ".h5" or p.name.startswith(".c") and p.suffix == ".tmp"
                    or p.name in (MANIFEST, f".{MANIFEST}.tmp", WRITING)) and p.is_file() and not p.is_symlink():
                p.unlink()

    def _drop_bad_rows(self, f, keys: set[str]) -> set[str]:
        """Rows without a key or without their case group (a write cut short) are removed."""
        d = f["cases"]
        rows = d[:]
        good = np.array([bool(k) and k.decode() in f["cases_data"] for k in rows["key"]], dtype=bool)
        if good.all():
            return keys
        kept = rows[good]
        d.resize((kept.shape[0],))
        d[:] = kept
        return {k.decode() for k in kept["key"]}

    def rows_from_file(self) -> list[dict]:
        """The rows of the open output file's table, as dicts (text fields decoded)."""
        return [{n: (r[n].decode() if isinstance(r[n], bytes) else r[n].item()) for n in self.dtype.names}
                for r in self.f["cases"][:]]

    # adding cases
    def add(self, row_arr: np.ndarray, result: dict):
        """Record one finished case: first in the journal, then in the output file, which is flushed.
        A failed write (a full disk) raises ``OSError``; :meth:`abort` then cleans up."""
        import h5py

        from ...results import h5io

        key = result["key"]
        part = self.journal / f"{key}.h5"
        tmp = self.journal / f".{key}.tmp"
        try:
            with h5io.writing(tmp) as j:
                g = j.create_group("case")
                self._write_case(g, row_arr, result)
            os.replace(tmp, part)
        finally:
            if tmp.exists():
                tmp.unlink()
        with h5py.File(part, "r") as src:
            try:
                self._copy_in(src, key)
                self.f.flush()
            except Exception:
                failed = h5io.write_error(self.f)
                if failed is None:
                    raise
                raise failed from None  # h5py surfaced a failed write as another type

    def _write_case(self, g, row_arr, result):
        from ...results.runfile import write_run_group

        g.attrs["row"] = np.void(row_arr.tobytes())
        g.attrs["error"] = result["error"]
        if result["summary"] is None:
            return
        if result.get("trajectory") is not None:
            write_run_group(g, result["trajectory"], result["summary"], result["reference_altitude_m"],
                            result["beta_max_rad"])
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
        """Mark the output complete or not and close it; a complete sweep's journal is removed
        (its case files, then the folder if nothing else is in it; never through a link)."""
        from ...results import h5io

        if self.f is not None:
            f, self.f = self.f, None
            try:
                f.attrs["complete"] = complete
            finally:
                h5io.close(f)
            self._unmark()  # closed: trusted by --resume
        if complete:
            self._clear_journal()
            try:
                self.journal.rmdir()
            except OSError:  # a link, or files auvsim did not write: left alone
                pass

    def _unmark(self) -> None:
        """Remove the journal's marker (the output is closed, or gone)."""
        with contextlib.suppress(FileNotFoundError):
            (self.journal / WRITING).unlink()

    def abort(self) -> None:
        """After a failed write (a full disk): close the output without writing more and remove it
        (it may be damaged; every finished case is in the journal, whose manifest lets
        ``--resume`` create it again); remove the journal too if it holds no case."""
        from ...results import h5io

        if self.f is not None:
            f, self.f = self.f, None
            with contextlib.suppress(OSError):
                h5io.close(f)
        with contextlib.suppress(OSError):
            self.path.unlink()
        self._unmark()
        if self.journal.is_dir() and not self.journal.is_symlink() and not any(self.journal.glob("c*.h5")):
            self._clear_journal()
            with contextlib.suppress(OSError):
                self.journal.rmdir()


def check_journal(path: Path) -> None:
    """Refuse an output whose journal (``OUT.journal``) is anything but a real folder or absent:
    a regular file, a symlink, a device (raises ``OutputError``)."""
    from ...results.runfile import OutputError

    journal = path.with_name(path.name + ".journal")
    if journal.is_symlink():
        raise OutputError(f"{journal}: the sweep's journal is a symbolic link; remove it or choose another output")
    if journal.exists() and not journal.is_dir():
        raise OutputError(f"{journal}: the sweep's journal exists and is not a folder; remove it or choose another "
                          "output")


def field_units(dtype) -> dict:
    """The unit of every field of the row ``dtype`` ("1" where it has none)."""
    u = {"settling_time_s": "s", "iae_m_s": "m s", "closed_loop_cost": "1", "solve_time_median_ms": "ms",
         "step_time_median_ms": "ms", "step_time_p95_ms": "ms", "max_abs_beta_rad": "rad", "tv_beta_rad": "rad",
         "min_altitude_m": "m", "max_abs_theta_rad": "rad", "backward_duration_s": "s",
         "state_bound_violation_max": "rad or m", "wall_time_s": "s", OFFSET_KEY: "m"}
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
