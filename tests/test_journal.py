"""The journals of auvsim 0.2 (commit 953c53b: the log ``cases.log`` of summary-only cases, signed
case files, the marker) are resumed by today's code: ``tests/data/journal_0_2/`` holds sweeps that
code wrote and left (``make.py`` there says how): a summary-only sweep SIGKILLed after 7 cases (its
output not trusted, the cases in the log only), one stopped after 7 (its output closed, the cases in
both), a sweep with trajectories SIGKILLed after 3 (its signed case files). ``--resume`` completes
each to the table of an uninterrupted sweep of today's code, runs none of the journaled cases again
(their wall times are kept, bit for bit) and loses none; the journal is gone afterwards."""

from __future__ import annotations

import shutil
import sqlite3
import struct
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest

from auvsim.results.readers import case_summaries

DATA = Path(__file__).resolve().parent / "data" / "journal_0_2"
OFFSETS = "-20:19:1"  # the 40 cases of make.py
TIMING = ("wall_time_s", "solve_time_median_ms", "step_time_median_ms", "step_time_p95_ms")


def legacy_log(journal: Path) -> dict[str, bytes]:
    """key -> row bytes of the whole records of a 0.2 log, read by its documented layout (two
    signature lines, then per record: b"AVR1", payload length and CRC-32 as little-endian uint32,
    the payload: key length (uint8), key, row length (uint32), row, JSON)."""
    data = (journal / "cases.log").read_bytes()
    pos = data.index(b"\n", data.index(b"\n") + 1) + 1
    out = {}
    while pos + 12 <= len(data):
        magic, n, crc = struct.unpack_from("<4sII", data, pos)
        payload = data[pos + 12 : pos + 12 + n]
        if magic != b"AVR1" or len(payload) != n or zlib.crc32(payload) != crc:
            break  # cut short by a kill
        k = payload[0]
        (rlen,) = struct.unpack_from("<I", payload, 1 + k)
        out[payload[1 : 1 + k].decode()] = payload[5 + k : 5 + k + rlen]
        pos += 12 + n
    return out


def journaled_wall_times(folder: Path, dtype) -> dict[str, float]:
    """The wall time of each case the 0.2 journal holds (its log's rows, its case files' rows)."""
    journal = folder / "o.h5.journal"
    rows = dict(legacy_log(journal)) if (journal / "cases.log").exists() else {}
    for p in journal.glob("c*.h5"):
        with h5py.File(p, "r") as f:
            rows[p.stem] = bytes(f["case"].attrs["row"])
    return {k: float(np.frombuffer(r, dtype=dtype)["wall_time_s"][0]) for k, r in rows.items()}


def table(path: Path) -> dict:
    """key -> the row's fields but the timings, its summary but the timings, its data's members."""
    out = {}
    with h5py.File(path, "r") as f:
        assert bool(f.attrs["complete"])
        rows = f["cases"][:]
        assert len({r["key"] for r in rows}) == len(rows)
        summaries = case_summaries(f)
        for r in rows:
            key = r["key"].decode()
            g = f["cases_data"].get(key)
            summ = {a: repr(v) for a, v in summaries.get(key, {}).items() if not a.startswith(("solve", "step"))}
            out[key] = (
                {n: repr(r[n]) for n in rows.dtype.names if n not in TIMING},
                summ,
                None if g is None else sorted(g),
            )
    return out


def _sweep(cli, folder: Path, summary_only: bool, *extra):
    flag = ["--summary-only"] if summary_only else []
    return cli(
        "sweep", folder / "s.yaml", "--offsets", OFFSETS, "--workers", "1", *flag, "-o", folder / "o.h5", "-q", *extra
    )


@pytest.mark.parametrize(
    "name, summary_only, journaled",
    [
        ("summary-killed", True, 7),
        pytest.param("summary-killed-cut", True, 6, marks=pytest.mark.thorough),  # further variants
        pytest.param("summary-stopped", True, 7, marks=pytest.mark.thorough),
        ("full-killed", False, 3),
    ],
)
def test_a_journal_of_auvsim_0_2_is_resumed(tmp_path, cli, name, summary_only, journaled):
    """Each sweep of 0.2 resumed (``summary-killed-cut``: its log's last record cut short by 5
    bytes, as a kill in the middle of its write left it: that case runs again)."""
    folder = tmp_path / name
    shutil.copytree(DATA / name.removesuffix("-cut"), folder)
    if name.endswith("-cut"):
        log = folder / "o.h5.journal" / "cases.log"
        log.write_bytes(log.read_bytes()[:-5])
    ref = tmp_path / "ref"
    ref.mkdir()
    shutil.copy(folder / "s.yaml", ref / "s.yaml")
    res = _sweep(cli, ref, summary_only)
    assert res.exit_code == 0, res.stderr
    with h5py.File(ref / "o.h5", "r") as f:
        dtype = f["cases"].dtype
    before = journaled_wall_times(folder, dtype)
    assert len(before) == journaled

    res = _sweep(cli, folder, summary_only, "--resume")
    assert res.exit_code == 0, res.stderr
    assert "Traceback" not in res.stderr
    assert ("was not closed by its writer" in res.stderr) == ("killed" in name), res.stderr
    assert table(folder / "o.h5") == table(ref / "o.h5")
    with h5py.File(folder / "o.h5", "r") as f:
        wall = {r["key"].decode(): float(r["wall_time_s"]) for r in f["cases"][:]}
    assert {k: wall[k] for k in before} == before  # the journaled cases were not run again
    assert not (folder / "o.h5.journal").exists()


class Stop(Exception):
    pass


class Some:
    """Runs the cases in this process; raises ``Stop`` after ``stop`` of them (a stopped sweep)."""

    def __init__(self, stop: int | None = None):
        self.stop, self.ran = stop, []

    def run(self, payloads, on_result):
        from auvsim.app import sweep as sw

        for p in payloads:
            if self.stop is not None and len(self.ran) >= self.stop:
                raise Stop
            self.ran.append(p["key"])
            on_result(sw.run_case(p))


def test_a_0_2_log_and_the_database_together(tmp_path, cli):
    """A 0.2 summary-only sweep (7 cases in its log) resumed by today's code and stopped after 5 more
    (committed to the journal's database beside the log), then resumed to the end: 40 - 12 cases
    run, each once; the table is the uninterrupted sweep's; log and database are gone."""
    from auvsim.app import sweep as sw

    folder = tmp_path / "summary-killed"
    shutil.copytree(DATA / "summary-killed", folder)
    ref = tmp_path / "ref"
    ref.mkdir()
    shutil.copy(folder / "s.yaml", ref / "s.yaml")
    assert _sweep(cli, ref, True).exit_code == 0
    spec = sw.load_sweep(folder / "s.yaml", OFFSETS, [], None)
    first = Some(stop=5)
    with pytest.raises(Stop):
        sw.run_sweep(spec, folder / "o.h5", first, True, True, False, False)
    journal = folder / "o.h5.journal"
    assert sorted(p.name for p in journal.iterdir()) == ["cases.log", "cases.sqlite", "manifest.json"]
    rest = Some()
    state = sw.run_sweep(spec, folder / "o.h5", rest, True, True, False, False)
    assert len(state.rows) == 40 and len(rest.ran) == 40 - 12 and not set(rest.ran) & set(first.ran)
    assert table(folder / "o.h5") == table(ref / "o.h5")
    assert not journal.exists()


@pytest.fixture
def stopped(tmp_path):
    """A summary-only sweep stopped after 3 cases (its output closed, its journal's database holding
    them), and a second one's journal database (another journal id)."""
    from auvsim.app import sweep as sw

    (tmp_path / "s.yaml").write_text((DATA / "summary-killed" / "s.yaml").read_text())
    spec = sw.load_sweep(tmp_path / "s.yaml", OFFSETS, [], None)
    for out in ("o.h5", "other.h5"):
        with pytest.raises(Stop):
            sw.run_sweep(spec, tmp_path / out, Some(stop=3), True, False, False, False)
    return tmp_path


@pytest.mark.parametrize(
    "name, kind",
    [
        ("cases.sqlite", "text"),
        ("cases.sqlite", "sqlite"),
        ("cases.sqlite", "other-journal"),
        ("cases.sqlite-wal", "text"),
        ("cases.sqlite-shm", "text"),
        ("cases.sqlite-journal", "text"),
        ("cases.log", "text"),
    ],
)
def test_a_file_not_auvsims_under_a_name_of_the_journals_log_is_refused(stopped, cli, name, kind):
    """Someone else's file as the journal's database (text; an SQLite database of their own; the
    database of another sweep's journal, signed with another id), as SQLite's side files beside
    it (SQLite would take them over, a rollback journal too, which auvsim never makes), or as 0.2's
    log: ``--resume`` is exit 2 in one line naming it, before any case, and the file is left as it
    was."""
    journal = stopped / "o.h5.journal"
    p = journal / name
    if kind == "text":
        p.write_bytes(b"mine\n")
    elif kind == "sqlite":
        p.unlink()
        con = sqlite3.connect(p)
        con.execute("CREATE TABLE notes (t TEXT)")
        con.commit()
        con.close()
    else:
        shutil.copy(stopped / "other.h5.journal" / "cases.sqlite", p)
    before = p.read_bytes()
    res = cli("sweep", stopped / "s.yaml", "--offsets", OFFSETS, "--workers", "1", "--summary-only", "-o",
              stopped / "o.h5", "-q", "--resume")  # fmt: skip
    assert res.exit_code == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr, res.stderr
    assert name in res.stderr and ("not the" in res.stderr or "not a file auvsim writes" in res.stderr), res.stderr
    assert p.read_bytes() == before


def test_the_log_read_in_one_thread_takes_cases_from_another(tmp_path):
    """``auvsim tune`` resumes a trial's sweep in the trial's thread (which reads the journal's
    database) while the thread that runs every trial's cases appends them (auvsim.app.tune.trials):
    the database is used by one thread at a time, but not always the one that opened it. Found
    by a resumed 40-trial tune whose sweep stopped with "SQLite objects created in a thread can
    only be used in that same thread"."""
    import threading

    from auvsim.app.sweep.journal import Journal

    dtype = np.dtype([("offset", "f8")])
    j = Journal(tmp_path / "o.h5", dtype)
    j.take()
    j.log.append("c0000000000000000", np.zeros(1, dtype).tobytes(), "", {"a": 1.0})
    j.log.close()
    seen = []
    reader = threading.Thread(target=lambda: seen.extend(k for k, *_ in j.log.records()))
    reader.start()
    reader.join()
    assert seen == ["c0000000000000000"]
    j.log.append("c0000000000000001", np.ones(1, dtype).tobytes(), "", None)  # this thread, not the reader
    closer = threading.Thread(target=j.log.close)
    closer.start()
    closer.join()
    assert [k for k, *_ in j.log.records()] == ["c0000000000000000", "c0000000000000001"]
    j.log.close()


def _sides(journal: Path) -> list[str]:
    """SQLite's side files of the journal's database: there while a connection to it is open (the
    last one to close folds the WAL in and removes both)."""
    return sorted(p.name for p in journal.glob("cases.sqlite-*"))


def test_a_journal_with_a_damaged_row_is_refused_and_its_database_closed(stopped):
    """A committed row of the wrong size (a database written by something else into our table):
    ``--resume`` is refused naming the file and the case, and the database is closed at once
    (nothing left for the garbage collector: Python 3.13 warns of each connection it finds)."""
    from auvsim.app import sweep as sw
    from auvsim.results.runfile import ResultsError

    journal = stopped / "o.h5.journal"
    con = sqlite3.connect(journal / "cases.sqlite")
    try:
        key = con.execute("SELECT key FROM cases ORDER BY n LIMIT 1").fetchone()[0]
        con.execute("UPDATE cases SET row = ? WHERE key = ?", (b"short", key))
        con.commit()
    finally:
        con.close()
    assert _sides(journal) == []
    spec = sw.load_sweep(stopped / "s.yaml", OFFSETS, [], None)
    with pytest.raises(ResultsError, match=f"cases.sqlite: the sweep's journal cannot be read .*{key}") as info:
        sw.run_sweep(spec, stopped / "o.h5", Some(), True, True, False, False)
    assert _sides(journal) == [], info.value  # closed although the exception (and its frames) is alive


@pytest.mark.parametrize("when", ["import", "close"])
def test_a_ctrl_c_while_the_output_is_written_closes_the_journal_and_a_resume_completes(stopped, monkeypatch, when):
    """A Ctrl-C while ``--resume`` writes rows into the output: the journal's cases, imported into an
    output created again (the output was removed), before any case runs; or the cases it ran, at
    the close. The output and the journal's database are closed on the way out (no side file left
    while the exception is alive), nothing journaled is lost, and the next ``--resume`` ends the
    sweep with every case run once."""
    from auvsim.app import sweep as sw
    from auvsim.app.sweep import sweepfile

    journal = stopped / "o.h5.journal"
    if when == "import":
        (stopped / "o.h5").unlink()
    spec = sw.load_sweep(stopped / "s.yaml", OFFSETS, [], None)
    real = sweepfile.SweepFile._write_batch

    def interrupted(self):
        if self._pending:
            raise KeyboardInterrupt
        real(self)

    monkeypatch.setattr(sweepfile.SweepFile, "_write_batch", interrupted)
    first = Some()
    with pytest.raises(KeyboardInterrupt) as info:
        sw.run_sweep(spec, stopped / "o.h5", first, True, True, False, False)
    assert _sides(journal) == [], info.value
    assert len(first.ran) == (0 if when == "import" else 40 - 3)
    monkeypatch.setattr(sweepfile.SweepFile, "_write_batch", real)
    rest = Some()
    state = sw.run_sweep(spec, stopped / "o.h5", rest, True, True, False, False)
    assert len(state.rows) == 40 and len(rest.ran) == (40 - 3 if when == "import" else 0)
    assert not journal.exists()
