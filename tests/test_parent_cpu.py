"""Issue 24, item 3: the sweep's parent keeps up; issue 34, item 4: its journal of summary-only
cases is an SQLite database. A summary-only case is one row of the journal's database
(``OUT.journal/cases.sqlite``, WAL, committed per case) and reaches the output in batches: a case
is in the journal before it is in the output, and a sweep killed (SIGKILL, a real process) at any
moment, also in the middle of a journal transaction, with the last commit torn in its WAL, or in
the middle of a batch, resumes to the table of an uninterrupted sweep: no case lost, none run
twice. A full disk (a real tmpfs) under the output's batch or under the journal's commit is exit 2
in one line, and ``--resume`` completes the sweep. The parent's CPU per case is measured by
``benchmarks/parent_cpu.py`` (docs/performance.md), never asserted here."""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import sqlite3
import struct
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from test_robustness import small_disk  # noqa: F401 - a fixture

from auvsim.app import sweep as sw
from auvsim.app.sweep import caselog, sweepfile
from auvsim.app.sweep import journal as jmod
from auvsim.results.readers import SUMMARY_TABLE, case_summaries

ROOT = Path(__file__).resolve().parents[1]
# about 0.05 s a case: 40 cases, long enough to be killed several times on the way
SMALL = {
    "name": "small",
    "duration_s": 20,
    "dt_s": 0.2,
    "seed": 1,
    "initial": {"offset_m": 5.0},
    "reference": {"altitude_m": 50.0},
    "seafloor": {"model": "flat"},
    "metrics": {"hold_s": 4, "settle_band_m": 1.0},
    "controller": {"model": "lti", "horizon_steps": 10, "weights": {"mode": "constant"}},
}
OFFSETS = "-20:19:1"  # 40 cases
TIMING = ("wall_time_s", "solve_time_median_ms", "step_time_median_ms", "step_time_p95_ms")


def scenario(tmp_path: Path) -> Path:
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(SMALL), encoding="utf-8")
    return p


def env() -> dict:
    """A child's environment: this tree on its path, no sweep's lifeline variable of this process."""
    e = {k: v for k, v in os.environ.items() if k not in ("AUVSIM_LIFELINE_PARENT", "PYTHONWARNINGS")}
    e["PYTHONPATH"] = str(ROOT) + (os.pathsep + e["PYTHONPATH"] if e.get("PYTHONPATH") else "")
    return e


def log_keys(journal: Path) -> list[str]:
    """The keys of the committed cases of a journal's database, in the order they were committed,
    read as any tool would (a read-only connection: it never folds the WAL into the database)."""
    db = journal / caselog.DB
    if not db.exists():
        return []
    con = sqlite3.connect(f"{db.absolute().as_uri()}?mode=ro", uri=True)
    try:
        return [k for (k,) in con.execute("SELECT key FROM cases ORDER BY n")]
    finally:
        con.close()


def journaled_wall_times(journal: Path) -> dict[str, float]:
    """key -> the wall time in the row of each case the journal's database has committed."""
    con = sqlite3.connect(f"{(journal / caselog.DB).absolute().as_uri()}?mode=ro", uri=True)
    try:
        rows = con.execute("SELECT key, row FROM cases").fetchall()
    finally:
        con.close()
    spec = sw.load_sweep(journal.parent / "s.yaml", OFFSETS, [], None)
    dtype = sw.row_dtype(spec, dict(spec.axes))
    return {k: float(np.frombuffer(r, dtype=dtype)["wall_time_s"][0]) for k, r in rows}


def table(path: Path) -> dict:
    """key -> the row's fields but the timings, its summary (values and the HDF5 types of its
    record; timing figures left out) and its case group's attributes and members, if it has one."""
    out = {}
    with h5py.File(path, "r") as f:
        assert bool(f.attrs["complete"])
        rows = f["cases"][:]
        assert len({r["key"] for r in rows}) == len(rows)
        summaries = case_summaries(f)
        records = f[SUMMARY_TABLE]
        assert len(records) == len({k for k in records["key"]}) == len(summaries)
        for r in rows:
            key = r["key"].decode()
            g = f["cases_data"].get(key)
            group = (
                None
                if g is None
                else (
                    {a: (repr(g.attrs[a]) if a != "row" else None, g.attrs.get_id(a).dtype.str) for a in g.attrs},
                    sorted(g),
                )
            )
            summ = {
                a: (repr(v), records.dtype[a].str)
                for a, v in summaries[key].items()
                if not a.startswith(("solve_time", "step_time"))
            }
            out[key] = ({n: repr(r[n]) for n in rows.dtype.names if n not in TIMING}, summ, group)
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted summary-only sweep (in-process, one worker) and its table."""
    from typer.testing import CliRunner

    from auvsim.app.cli import app

    d = tmp_path_factory.mktemp("ref")
    out = d / "ref.h5"
    res = CliRunner().invoke(
        app, ["sweep", str(scenario(d)), "--offsets", OFFSETS, "--workers", "1", "--summary-only", "-o", str(out), "-q"]
    )
    assert res.exit_code == 0, res.stderr
    return table(out)


def _start(code: str | None, *args, cwd: Path) -> subprocess.Popen:
    """``python -m auvsim ARGS`` (or ``python -c CODE ARGS``, CODE ending by calling the command) in its
    own session, so that a kill of its process group takes the workers too."""
    head = [sys.executable, "-m", "auvsim"] if code is None else [sys.executable, "-c", code]
    return subprocess.Popen(
        [*head, *map(str, args)],
        cwd=cwd,
        env=env(),
        start_new_session=True,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )


def _kill(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    proc.stderr.close()


def _args(sp: Path, out: Path, *extra) -> list:
    return ["sweep", sp, "--offsets", OFFSETS, "--workers", "1", "--summary-only", "-o", out, "-q", *extra]


MAIN = "\nimport sys\nfrom auvsim.app.cli import main\nsys.argv = ['auvsim'] + sys.argv[1:]\nmain()\n"
# the sweep kills itself in the middle of its 6th journal transaction: the case's row inserted,
# not committed
KILL_IN_COMMIT = (
    """
import os, signal
from auvsim.app.sweep import caselog
real, seen = caselog.CaseLog._insert, [0]
def insert_then_kill(self, values):
    seen[0] += 1
    if seen[0] == 6:
        self._con.execute("BEGIN")
        self._con.execute(caselog.INSERT, values)
        os.kill(os.getpid(), signal.SIGKILL)
    real(self, values)
caselog.CaseLog._insert = insert_then_kill
"""
    + MAIN
)
# the resumed sweep kills itself while it writes its first batch of new rows into the output (the
# table grown, the rows not yet written); its first batch is the journal's cases it imports
KILL_IN_BATCH = (
    """
import os, signal
import h5py
real, seen = h5py.Dataset.write_direct, [0]
def kill(self, *a, **k):
    if self.name == "/cases":
        seen[0] += 1
        if seen[0] == 2:
            os.kill(os.getpid(), signal.SIGKILL)
    return real(self, *a, **k)
h5py.Dataset.write_direct = kill
"""
    + MAIN
)


def test_killed_several_times_resumes_to_the_uninterrupted_table(tmp_path, cli, wait_until, reference):
    """A real summary-only sweep SIGKILLed (its process group) once 3 of its cases are journaled;
    its ``--resume`` (a real process) killed once 10 more are; then a process that kills itself in
    the middle of a journal transaction; then one that kills itself while it writes rows into the output;
    then ``--resume`` to the end (in-process). Each kill leaves the marker; each resume rebuilds the
    output from the journal and runs only the missing cases. The final table, case groups and
    summaries equal the uninterrupted sweep's (timings aside): none lost; every case journaled
    before a kill keeps its wall time, to the bit: none run twice; and the journal is gone."""
    sp = scenario(tmp_path)
    out = tmp_path / "o.h5"
    journal = out.with_name(out.name + ".journal")
    seen = []
    for extra, until in (((), 3), (("--resume",), 10)):
        before = len(log_keys(journal))
        proc = _start(None, *_args(sp, out, *extra), cwd=tmp_path)
        try:
            wait_until(lambda: len(log_keys(journal)) >= before + until, proc, f"{until} more cases were journaled")  # noqa: B023 (called within this iteration)
        finally:
            _kill(proc)
        assert proc.returncode == -signal.SIGKILL
        assert (journal / jmod.WRITING).is_file() and not list(journal.glob("c*.h5"))
        seen.append(len(log_keys(journal)))
    for code in (KILL_IN_COMMIT, KILL_IN_BATCH):
        proc = _start(code, *_args(sp, out, "--resume"), cwd=tmp_path)
        try:
            proc.wait()
        finally:
            _kill(proc)
        assert proc.returncode == -signal.SIGKILL, proc.returncode
        seen.append(len(log_keys(journal)))
    assert seen[0] >= 3 and seen[1] >= seen[0] + 10 and seen[2] == seen[1] + 5 and seen[3] > seen[2], seen
    before = journaled_wall_times(journal)
    assert len(before) == seen[3]
    res = cli(*_args(sp, out, "--resume"))
    assert res.exit_code == 0, res.stderr
    assert "was not closed by its writer" in res.stderr
    assert table(out) == reference
    with h5py.File(out, "r") as f:
        wall = {r["key"].decode(): float(r["wall_time_s"]) for r in f["cases"][:]}
    assert {k: wall[k] for k in before} == before
    assert not journal.exists()
    # each kill set one untrusted output aside, none replaced another
    asides = sorted(p.name for p in tmp_path.glob("o.h5.unreadable*"))
    assert asides == ["o.h5.unreadable"] + [f"o.h5.unreadable.{n}" for n in range(2, len(asides) + 1)]
    assert len(asides) == 4


class Recorded:
    """An executor that runs each case once in this process and replays it (fast, deterministic);
    ``stop_after``: raise ``Stop`` after that many results (as a failed sweep would)."""

    cache: dict = {}

    def __init__(self, stop_after: int | None = None):
        self.stop_after, self.n = stop_after, 0

    def run(self, payloads, on_result):
        for p in payloads:
            if self.stop_after is not None and self.n >= self.stop_after:
                raise Stop
            if p["key"] not in self.cache:
                self.cache[p["key"]] = sw.run_case(p)
            self.n += 1
            on_result(dict(self.cache[p["key"]]))


class Stop(Exception):
    pass


def test_rows_reach_the_output_in_batches_after_the_journal(tmp_path, monkeypatch):
    """40 cases with batches of 16 (no time limit): the table grows 3 times (16, 16, then 8 at the
    close), each batch's cases are in the log before the batch is written, no journal file per case."""
    monkeypatch.setattr(sweepfile, "BATCH_CASES", 16)
    monkeypatch.setattr(sweepfile, "BATCH_S", float("inf"))
    spec = sw.load_sweep(scenario(tmp_path), OFFSETS, [], None)
    out = tmp_path / "o.h5"
    journal = out.with_name(out.name + ".journal")
    grown, real = [], sweepfile.SweepFile._write_batch

    def write_batch(self):
        pending = [p[0] for p in self._pending]
        if pending:
            assert set(pending) <= set(log_keys(journal)), "a case reached the output before the journal"
            assert not list(journal.glob("c*.h5"))
            grown.append(len(pending))
        real(self)

    monkeypatch.setattr(sweepfile.SweepFile, "_write_batch", write_batch)
    state = sw.run_sweep(spec, out, Recorded(), True, False, False, False)
    assert len(state.rows) == 40 and grown == [16, 16, 8]
    assert not journal.exists()


# a summary-only sweep that SIGKILLs itself once 7 cases are journaled: its database's WAL holds
# them (a kill leaves the WAL as it is; only a clean close folds it into the database)
KILL_AFTER_7 = """
import os, signal, sys
from pathlib import Path
from auvsim.app import sweep as sw
class Seven:
    def run(self, payloads, on_result):
        for i, p in enumerate(payloads):
            if i == 7:
                os.kill(os.getpid(), signal.SIGKILL)
            on_result(sw.run_case(p))
spec = sw.load_sweep(Path(sys.argv[1]), sys.argv[2], [], None)
sw.run_sweep(spec, Path(sys.argv[3]), Seven(), True, False, False, False)
"""


@pytest.mark.parametrize("damage", ["cut", "checksum", "salt", "tail"])
def test_a_torn_last_commit_is_dropped_and_its_case_runs_again(tmp_path, damage, reference):
    """A real summary-only sweep SIGKILLed once 7 cases are committed, whose WAL then has its last
    frame (the 7th case's commit) cut short, failing its checksum or with the salt of another WAL
    generation (what a write torn by a power cut leaves), or has part of a frame after it: the
    journal holds the 6 (or 7) whole commits; ``--resume`` imports them and runs the others
    (interrupted again after 5 cases, whose commits the next resume reads); the table then equals
    the uninterrupted sweep's, each case run once."""
    sp = scenario(tmp_path)
    spec = sw.load_sweep(sp, OFFSETS, [], None)
    out = tmp_path / "o.h5"
    journal = out.with_name(out.name + ".journal")
    proc = _start(KILL_AFTER_7, sp, OFFSETS, out, cwd=tmp_path)
    try:
        proc.wait()
    finally:
        _kill(proc)
    assert proc.returncode == -signal.SIGKILL, proc.returncode
    wal = journal / (caselog.DB + "-wal")
    data = wal.read_bytes()
    (page,) = struct.unpack_from(">I", data, 8)  # the WAL header: magic, version, page size, ...
    frame = 24 + page  # a frame: page number, database size (a commit's), salts, checksums; the page
    n = (len(data) - 32) // frame
    assert len(data) == 32 + n * frame and n >= 7, (len(data), page)
    last = 32 + (n - 1) * frame
    if damage == "cut":
        data = data[: last + frame // 2]
    elif damage == "checksum":
        data = data[: last + 24 + page // 2] + bytes([data[last + 24 + page // 2] ^ 1]) + data[last + 25 + page // 2 :]
    elif damage == "salt":
        data = data[: last + 8] + bytes([data[last + 8] ^ 1]) + data[last + 9 :]
    else:
        data += data[last : last + frame // 2]
    wal.write_bytes(data)
    whole = 7 if damage == "tail" else 6
    assert len(log_keys(journal)) == whole
    with pytest.raises(Stop):
        sw.run_sweep(spec, out, Recorded(stop_after=5), True, True, False, False)
    assert len(log_keys(journal)) == whole + 5
    ex = Recorded()
    state = sw.run_sweep(spec, out, ex, True, True, False, False)
    assert ex.n == 40 - whole - 5
    assert len(state.rows) == 40
    assert table(out) == reference


def test_the_log_keeps_what_the_output_gets(tmp_path):
    """A summary value that is a numpy scalar is journaled as its plain value, and the output gets
    the value as the log holds it (what a resume reads back), so a rebuilt output cannot differ."""
    spec = sw.load_sweep(scenario(tmp_path), "0:1:1", [], None)
    sf = sweepfile.SweepFile(
        tmp_path / "o.h5",
        spec,
        True,
        {"sweep_spec": spec.to_json(), "scenario_yaml": spec.text, "summary_only": True},
        sw.row_dtype(spec, dict(spec.axes)),
    )
    sf.create()
    case = sw.expand(spec)[0]
    result = sw.run_case(
        {
            "key": case.key,
            "data": sw.case_data(spec, case),
            "source": spec.source,
            "base_dir": str(spec.base_dir),
            "summary_only": True,
        }
    )
    result["summary"] = dict(result["summary"], qp_failures=np.int64(3), iae_m_s=np.float64(1.5))
    sf.add(sw.make_row(sf.dtype, spec, case, result), result)
    sf.close(False)
    with h5py.File(tmp_path / "o.h5", "r") as f:
        s = case_summaries(f)[case.key]
        assert s["qp_failures"] == 3 and f[SUMMARY_TABLE].dtype["qp_failures"] == np.int64
        assert s["iae_m_s"] == 1.5 and f[SUMMARY_TABLE].dtype["iae_m_s"] == np.float64

    (rec,) = sf.j.log.records()  # opens the log again: closed here, not left to the garbage collector
    sf.j.log.close()
    logged = rec[3]
    assert rec[0] == case.key and logged["qp_failures"] == 3 and isinstance(logged["qp_failures"], int)


def fill(path: Path) -> None:
    """Write ``path`` until its file system is full (``ENOSPC``)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL)
    try:
        for chunk in (1 << 20, 4096, 1):
            block = b"\0" * chunk
            while True:
                try:
                    if os.write(fd, block) < chunk:
                        break
                except OSError as exc:
                    assert exc.errno == errno.ENOSPC
                    break
    finally:
        os.close(fd)


@pytest.mark.parametrize(
    "where, at, journaled",
    [("batch", 2, 32), ("batch", 3, 40), ("journal", 20, 19)],
    ids=["second batch", "at the close", "journal commit"],
)
def test_summary_only_sweep_to_a_full_disk_resumes_from_its_log(
    tmp_path,
    small_disk,  # noqa: F811 (the fixture imported above, by name)
    cli,
    reference,
    monkeypatch,
    where,
    at,
    journaled,
):
    """A summary-only sweep (batches of 16 cases, no time limit, chunks of 16 records, so that
    each batch writes new chunks of both tables) whose real tmpfs is filled by another file right
    before its second batch is written, or its last one (8 cases), at the close, or before the
    journal commits its 20th case (SQLite's ``SQLITE_FULL``, rolled back): exit 2 in one line,
    no "Exception ignored", the output removed, the journal kept with every case journaled before
    the failure; once there is space, ``--resume`` creates the output again from the journal and
    ends with the uninterrupted table. (A batch's flush writes the tables' chunks and then the
    metadata; a failed write raised inside HDF5 used to leave the exception set for the writes
    after it, and the garbage collector segfaulted.)"""
    monkeypatch.setattr(sweepfile, "BATCH_CASES", 16)
    monkeypatch.setattr(sweepfile, "BATCH_S", float("inf"))
    monkeypatch.setattr(sweepfile, "TABLE_CHUNK", 16)
    disk = small_disk(2 << 20)
    write, calls = sweepfile._write_cases, []
    insert, commits = caselog.CaseLog._insert, []

    def filled_then_written(f, pending, dtype):
        calls.append(len(pending))
        if where == "batch" and len(calls) == at:
            fill(disk / "filler")
        write(f, pending, dtype)

    def filled_then_committed(self, values):
        commits.append(values[0])
        if where == "journal" and len(commits) == at:
            fill(disk / "filler")
        insert(self, values)

    monkeypatch.setattr(sweepfile, "_write_cases", filled_then_written)
    monkeypatch.setattr(caselog.CaseLog, "_insert", filled_then_committed)
    sp = scenario(tmp_path)
    res = cli(*_args(sp, disk / "o.h5"))
    assert res.exit_code == 2, res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "No space left on device" in res.stderr and "--resume completes the sweep" in res.stderr, res.stderr
    assert f"after {journaled} of 40 cases" in res.stderr, res.stderr
    journal = disk / "o.h5.journal"
    assert calls == ([16, 16, 8][:at] if where == "batch" else [16])
    assert sorted(p.name for p in disk.iterdir()) == ["filler", "o.h5.journal"]
    assert len(log_keys(journal)) == journaled
    import gc

    gc.collect()  # what the failed write left is collected here, not at some later test
    (disk / "filler").unlink()
    monkeypatch.setattr(sweepfile, "_write_cases", write)
    monkeypatch.setattr(caselog.CaseLog, "_insert", insert)
    res = cli(*_args(sp, disk / "o.h5", "--resume"))
    assert res.exit_code == 0, res.stderr
    assert table(disk / "o.h5") == reference
    assert sorted(p.name for p in disk.iterdir()) == ["o.h5"]


def test_case_summaries_reads_the_table_and_0_2_s_summary_groups(tmp_path):
    """A file with both layouts (a 0.2 summary-only sweep resumed by this version): a case's summary
    from its record of ``cases_summary``, another's from the attributes of its group's ``summary``
    (text decoded, numbers as Python numbers); an error case's group without a summary is left out."""
    recorded = {"verdict": "converged", "qp_failures": 2, "iae_m_s": 1.5}
    with h5py.File(tmp_path / "w.h5", "w") as f:
        cd = f.create_group("cases_data")
        old = cd.create_group("cold").create_group("summary")
        old.attrs["verdict"], old.attrs["qp_failures"], old.attrs["iae_m_s"] = "diverged", np.int64(0), np.float64(7.0)
        cd.create_group("cerror").attrs["error"] = "RuntimeError: boom"
        sweepfile._append_summaries(f, [("cnew", recorded)])
    with h5py.File(tmp_path / "w.h5", "r") as f:
        got = case_summaries(f)
    assert got == {"cnew": recorded, "cold": {"verdict": "diverged", "qp_failures": 0, "iae_m_s": 7.0}}
    assert all(type(v) is type(recorded[k]) for s in got.values() for k, v in s.items())


@pytest.mark.parametrize("lost", ["row", "record"])
def test_resume_drops_a_row_without_its_summary_and_a_summary_without_its_row(tmp_path, reference, lost):
    """A closed, incomplete summary-only output whose last case lost its table row (its summary
    record left) or its summary record (its row left): ``--resume`` drops the other half too, runs
    the case again from the journal, and ends with the uninterrupted table, each case once."""
    spec = sw.load_sweep(scenario(tmp_path), OFFSETS, [], None)
    out = tmp_path / "o.h5"
    with pytest.raises(Stop):
        sw.run_sweep(spec, out, Recorded(stop_after=7), True, False, False, False)
    with h5py.File(out, "r+") as f:  # closed by its writer: trusted by --resume, then repaired
        name = "cases" if lost == "row" else SUMMARY_TABLE
        d = f[name]
        assert d.shape == (7,)
        d.resize((6,))
    state = sw.run_sweep(spec, out, Recorded(), True, True, False, False)
    assert len(state.rows) == 40
    assert table(out) == reference
