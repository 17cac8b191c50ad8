"""Issue 25, item 2: auvsim's own side files never destroy a user's file. auvsim removes or replaces
only files it created and can prove it created; a name it needs that holds someone else's file is
a refusal, exit 2, naming it (docs/robustness.md, "Side files").

One family per class, each with real ``python -m auvsim`` processes where the process is the
point (two writers at once; a writer paused with SIGSTOP at a chosen point, so the timing is
certain however slow the machine; SIGKILL), and variants beyond the issue's examples:

- the lock ``OUT.lock``: a user's file of any kind under that name (text, empty, an HDF5 result,
  a folder, a FIFO, a link), a result written as ``x.h5.lock`` before, while and after
  ``run -o x.h5`` holds its lock;
- the journal ``OUT.journal/``: files a user puts in it before the sweep, while it runs, after a
  kill; a file under the very name of a case's journal file, of the journal's database or of
  SQLite's side files beside it (``cases.sqlite-wal``, ``-shm``); a folder auvsim did not make;
- names shared by two outputs: ``sweep -o b`` with ``sweep -o b.journal`` (at once, and with either
  paused at its lock, its open output, its third case), ``run -o b.journal``, outputs inside a
  journal, named like an auvsim lock or temporary file, and ``OUT.unreadable``.

A command that must be refused before it does any work runs in this process (``refused``): what
it meets, the other auvsim process, its lock, its journal, is real; only the refused command saves
a process start (the module took 97 s with a process for each, 61 s so).

No check waits on a clock: a test waits on progress (a file, a lock's pid, a journal's cases) and
pytest-timeout ends a hang. The everyday suite keeps at least one variant of each family; the
further ones are marked ``thorough`` (``python -m pytest -m thorough tests/test_side_files.py``).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import sqlite3
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import h5py
import pytest
import yaml
from small_scenario import SMALL

from auvsim.app import sweep as sw

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ("--offsets", "0:7:1", "--workers", "1", "-q")  # 8 cases, about 0.1 s each (sweep_scenario)


def scenario(d: Path, name: str = "s.yaml", **changes) -> Path:
    p = d / name
    p.write_text(yaml.safe_dump({**SMALL, **changes}), encoding="utf-8")
    return p


def sweep_scenario(d: Path) -> Path:
    """The sweeps' scenario: 60 s a case, so that a sweep is seen at each point on its way."""
    return scenario(d, "s.yaml", duration_s=60.0)


def env() -> dict:
    e = {k: v for k, v in os.environ.items() if k not in ("AUVSIM_LIFELINE_PARENT", "PYTHONWARNINGS")}
    e["PYTHONPATH"] = str(ROOT) + (os.pathsep + e["PYTHONPATH"] if e.get("PYTHONPATH") else "")
    return e


@dataclass
class Outcome:
    code: int
    out: str
    err: str


def start(*args, cwd: Path) -> subprocess.Popen:
    """``python -m auvsim ARGS`` in ``cwd``, in its own session (so that a kill takes its workers)."""
    return subprocess.Popen(
        [sys.executable, "-m", "auvsim", *map(str, args)],
        cwd=cwd,
        env=env(),
        start_new_session=True,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def finish(proc: subprocess.Popen) -> Outcome:
    out, err = proc.communicate()
    return Outcome(proc.returncode, out.decode("utf-8", "replace"), err.decode("utf-8", "replace"))


def run(*args, cwd: Path) -> Outcome:
    return finish(start(*args, cwd=cwd))


def refused(*args, cwd: Path) -> Outcome:
    """``auvsim ARGS`` in ``cwd``, in this process: for a command that must be refused (exit 2)
    before it does any work. What it meets (another auvsim's lock, journal, paused process) is
    real; only the refused command itself saves a process start (about 2 s of CPU a command)."""
    from typer.testing import CliRunner

    from auvsim.app.cli import app

    with contextlib.chdir(cwd):
        res = CliRunner().invoke(app, [str(a) for a in args])
    return Outcome(res.exit_code, res.stdout, res.stderr)


def kill(proc: subprocess.Popen) -> None:
    """SIGKILL the process group of ``proc`` (if it still runs) and reap it."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate()


def exit2(o: Outcome, *words) -> str:
    """Exit 2 (never 1), no traceback, each word in the one-line message."""
    assert o.code == 2, (o.code, o.err[-3000:])
    assert "Traceback" not in o.err and "internal error" not in o.err, o.err
    for w in words:
        assert w in o.err, (w, o.err)
    return o.err


def ok(o: Outcome) -> Outcome:
    assert o.code == 0, (o.code, o.err[-3000:])
    return o


def lock_pid(lock: Path) -> int | None:
    try:
        m = re.fullmatch(r"auvsim output lock\npid ([0-9]+)\n", lock.read_text())
    except (OSError, UnicodeDecodeError):
        return None
    return int(m.group(1)) if m else None


@contextlib.contextmanager
def paused(proc: subprocess.Popen, ready, what: str, wait_until):
    """Wait until ``ready()`` holds for the running ``proc``, stop it (SIGSTOP) for the block, then let
    it go on (SIGCONT); a failure kills it."""
    try:
        wait_until(ready, proc, what)
        proc.send_signal(signal.SIGSTOP)
        assert proc.poll() is None, f"the process ended before {what}"
        yield
    except BaseException:
        proc.send_signal(signal.SIGCONT)
        kill(proc)
        raise
    proc.send_signal(signal.SIGCONT)


def snapshot(*paths: Path) -> dict:
    """What identifies each path: its kind, inode and bytes (a folder: its names)."""
    out = {}
    for p in paths:
        st = os.lstat(p)
        if p.is_symlink():
            out[p] = ("link", st.st_ino, os.readlink(p))
        elif p.is_dir():
            out[p] = ("dir", st.st_ino, sorted(os.listdir(p)))
        elif p.is_fifo():
            out[p] = ("fifo", st.st_ino)
        else:
            out[p] = ("file", st.st_ino, p.read_bytes())
    return out


def journaled(journal: Path) -> int:
    """How many summary-only cases the journal's database has committed (read-only, as any tool)."""
    db = journal / "cases.sqlite"
    if not db.is_file():
        return 0
    con = sqlite3.connect(f"{db.absolute().as_uri()}?mode=ro", uri=True)
    try:
        return con.execute("SELECT count(*) FROM cases").fetchone()[0]
    finally:
        con.close()


def rows(path: Path) -> dict:
    """key -> (offset, verdict) of a complete sweep file."""
    with h5py.File(path, "r") as f:
        assert bool(f.attrs["complete"])
        return {r["key"].decode(): (float(r["initial.offset_m"]), r["verdict"].decode()) for r in f["cases"][:]}


@pytest.fixture(scope="module")
def result_file(tmp_path_factory):
    """A real auvsim results file (a run), to stand for a user's result."""
    d = tmp_path_factory.mktemp("result")
    ok(run("run", scenario(d), "-o", "r.h5", "-q", cwd=d))
    return (d / "r.h5").read_bytes()


def foreign(p: Path, kind: str, result: bytes, d: Path) -> None:
    """Put someone else's file of ``kind`` under the name ``p``."""
    if kind == "text":
        p.write_text("my notes\n")
    elif kind == "empty":
        p.write_bytes(b"")
    elif kind == "pid-and-more":
        p.write_text("1234\nmy notes\n")
    elif kind == "hdf5":
        p.write_bytes(result)
    elif kind == "folder":
        p.mkdir()
        (p / "inside.txt").write_text("mine")
    elif kind == "fifo":
        os.mkfifo(p)
    elif kind == "symlink":
        (d / "target.txt").write_text("the target")
        p.symlink_to(d / "target.txt")


# == 1. the lock file ============================================================================
KINDS = ["text", "empty", "pid-and-more", "hdf5", "folder", "fifo", "symlink"]
THOROUGH = pytest.mark.thorough  # a further variant (conftest: python -m pytest -m thorough)
EVERYDAY_LOCK = {("run", "text"), ("run", "empty"), ("run --force", "hdf5"), ("sweep", "fifo")}


LOCK_CASES = [("run", k) for k in KINDS] + [(c, k) for c in ("run --force", "sweep") for k in ("empty", "hdf5", "fifo")]


@pytest.mark.parametrize(
    "command, kind", [pytest.param(c, k, marks=() if (c, k) in EVERYDAY_LOCK else THOROUGH) for c, k in LOCK_CASES]
)
def test_a_users_file_under_the_lock_name_is_refused_untouched(tmp_path, result_file, kind, command):
    """The issue's example (a plain ``run -o OUT`` truncated and deleted ``OUT.lock``) and its
    variants: whatever someone else's file is named ``OUT.lock``, a real ``run`` (with and without
    ``--force``) or ``sweep`` is refused with exit 2 naming it, and it is left as it was; no output
    and no journal is made."""
    sp = scenario(tmp_path)
    lock = tmp_path / "OUT.lock"
    foreign(lock, kind, result_file, tmp_path)
    before = snapshot(lock)
    args = (
        ["run", sp, "-o", "OUT", "-q"] + (["--force"] if "force" in command else [])
        if command != "sweep"
        else ["sweep", sp, "-o", "OUT", *SWEEP]
    )
    exit2(refused(*args, cwd=tmp_path), "OUT.lock", "not an auvsim lock file")
    assert snapshot(lock) == before
    assert not (tmp_path / "OUT").exists() and not (tmp_path / "OUT.journal").exists()
    assert not list(tmp_path.glob(".*tmp*"))


def test_a_result_named_like_a_lock_is_never_destroyed(tmp_path, wait_until):
    """The issue's example (a result written as ``x.h5.lock`` was destroyed by a later ``run -o x.h5``)
    at three timings, real processes each:
    before: ``run -o x.h5.lock`` completes, then ``run -o x.h5`` is refused naming it;
    while: ``run -o x.h5.lock`` (also with --force) while ``run -o x.h5`` is paused holding its lock is
    refused (the lock is auvsim's side file), then x.h5 completes and its lock is gone;
    around: ``run -o x.h5.lock`` paused before its rename while ``run -o x.h5`` runs to the end; it
    then renames its result into the name the other's lock has left (exit 0)."""
    sp = scenario(tmp_path)
    slow = scenario(tmp_path, "slow.yaml", duration_s=200.0, simulation={"substeps": 1000})
    ok(run("run", sp, "-o", "x.h5.lock", "-q", cwd=tmp_path))
    result = snapshot(tmp_path / "x.h5.lock")
    exit2(refused("run", sp, "-o", "x.h5", "-q", cwd=tmp_path), "x.h5.lock", "not an auvsim lock file")
    exit2(refused("run", sp, "-o", "x.h5", "--force", "-q", cwd=tmp_path), "x.h5.lock")
    assert snapshot(tmp_path / "x.h5.lock") == result and not (tmp_path / "x.h5").exists()
    (tmp_path / "x.h5.lock").unlink()

    first = start("run", slow, "-o", "x.h5", "-q", cwd=tmp_path)
    with paused(first, lambda: lock_pid(tmp_path / "x.h5.lock") == first.pid, "run -o x.h5 held its lock", wait_until):
        lock = snapshot(tmp_path / "x.h5.lock")
        for extra in ([], ["--force"]):
            exit2(
                refused("run", sp, "-o", "x.h5.lock", *extra, "-q", cwd=tmp_path),
                "x.h5.lock",
                "lock file of another auvsim output",
            )
        assert snapshot(tmp_path / "x.h5.lock") == lock
    ok(finish(first))
    assert (tmp_path / "x.h5").is_file() and not (tmp_path / "x.h5.lock").exists()

    (tmp_path / "x.h5").unlink()
    second = start("run", slow, "-o", "x.h5.lock", "-q", cwd=tmp_path)
    with paused(
        second,
        lambda: lock_pid(tmp_path / "x.h5.lock.lock") == second.pid,
        "run -o x.h5.lock held its own lock",
        wait_until,
    ):
        ok(run("run", sp, "-o", "x.h5", "-q", cwd=tmp_path))  # its lock x.h5.lock comes and goes
    ok(finish(second))
    with h5py.File(tmp_path / "x.h5.lock", "r") as f:
        assert f.attrs["kind"] == "run"
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix != ".yaml") == ["x.h5", "x.h5.lock"]


@THOROUGH
def test_a_run_that_would_rename_onto_a_live_lock_is_refused(tmp_path, wait_until):
    """``run -o x.h5.lock`` starts first (x.h5.lock free), then ``run -o x.h5`` takes its lock
    x.h5.lock and is paused holding it: the first, at its rename, finds the name now holds an auvsim
    lock and is refused (exit 2, nothing renamed, its temporary file removed); the second completes."""
    slow = scenario(tmp_path, "slow.yaml", duration_s=200.0, simulation={"substeps": 1000})
    sp = scenario(tmp_path)
    first = start("run", sp, "-o", "x.h5.lock", "-q", cwd=tmp_path)
    with paused(
        first, lambda: lock_pid(tmp_path / "x.h5.lock.lock") == first.pid, "run -o x.h5.lock held its lock", wait_until
    ):
        second = start("run", slow, "-o", "x.h5", "-q", cwd=tmp_path)
        with paused(
            second, lambda: lock_pid(tmp_path / "x.h5.lock") == second.pid, "run -o x.h5 held its lock", wait_until
        ):
            first.send_signal(signal.SIGCONT)
            exit2(finish(first), "x.h5.lock", "lock file of another auvsim output")
            assert lock_pid(tmp_path / "x.h5.lock") == second.pid
        ok(finish(second))
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix != ".yaml") == ["x.h5"]


@THOROUGH
def test_a_stale_auvsim_lock_is_taken_over_and_a_live_one_named(tmp_path, wait_until):
    """A signed lock left by a killed writer (SIGKILL while it held it) is stale: the next writer
    takes it over (exit 0) and removes it at the end; a held one is named with its pid."""
    slow = scenario(tmp_path, "slow.yaml", duration_s=200.0, simulation={"substeps": 1000})
    first = start("run", slow, "-o", "r.h5", "-q", cwd=tmp_path)
    with paused(first, lambda: lock_pid(tmp_path / "r.h5.lock") == first.pid, "the run held its lock", wait_until):
        exit2(
            refused("run", scenario(tmp_path), "-o", "r.h5", "--force", "-q", cwd=tmp_path),
            "in use by another auvsim process",
            f"pid {first.pid}",
        )
        kill(first)
    assert lock_pid(tmp_path / "r.h5.lock") == first.pid  # left by the kill
    ok(run("run", scenario(tmp_path), "-o", "r.h5", "-q", cwd=tmp_path))
    assert not (tmp_path / "r.h5.lock").exists() and (tmp_path / "r.h5").is_file()


# == 2. the journal's files ======================================================================
USER_FILES = {
    "c1.h5": b"my c1",
    "cnotes.h5": b"notes",
    "c0000000000000000.h5": b"key-shaped",
    ".c0000000000000000.tmp": b"tmp-shaped",
    ".c0000000000000000.h5.tmp-1": b"new-tmp-shaped",
    ".manifest.json.tmp-1": b"{}",
    "notes.txt": b"mine",
}


EXTRA = ["cresult.h5", "c1111111111111111.h5"]  # a real HDF5 result; another journal's signed case file


def _put_user_files(journal: Path, result: bytes, other_case: bytes) -> dict:
    for name, data in USER_FILES.items():
        (journal / name).write_bytes(data)
    (journal / "cresult.h5").write_bytes(result)
    (journal / "c1111111111111111.h5").write_bytes(other_case)
    return snapshot(*(journal / n for n in [*USER_FILES, *EXTRA]))


@pytest.fixture(scope="module")
def other_case(tmp_path_factory):
    """A case file auvsim signed in the journal of another sweep (another journal id), as a user
    might copy it: the bytes of its first case file (an in-process sweep stopped after one case)."""
    d = tmp_path_factory.mktemp("other")
    spec = sw.load_sweep(sweep_scenario(d), "0:7:1", [], None)

    class OneCase:
        def run(self, payloads, on_result):
            on_result(sw.run_case(payloads[0]))
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sw.run_sweep(spec, d / "o.h5", OneCase(), False, False, False, False)
    (case,) = (d / "o.h5.journal").glob("c*.h5")
    data = case.read_bytes()
    assert data.startswith(b"auvsim sweep journal case 1\n")
    return data


@pytest.fixture(scope="module")
def reference_rows(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref")
    ok(run("sweep", sweep_scenario(d), "-o", "ref.h5", *SWEEP, cwd=d))
    return rows(d / "ref.h5")


@pytest.mark.parametrize(
    "when, summary_only",
    [
        pytest.param("while-it-runs", True, id="while-it-runs-summary-only", marks=THOROUGH),
        pytest.param("after-a-kill", False, id="after-a-kill-full"),
        pytest.param("while-it-runs", False, id="while-it-runs-full", marks=THOROUGH),
        pytest.param("after-a-kill", True, id="after-a-kill-summary-only", marks=THOROUGH),
    ],
)
def test_files_a_user_puts_in_a_journal_survive_the_sweep(
    tmp_path, wait_until, result_file, other_case, reference_rows, summary_only, when
):
    """The issue's example (a user's ``c*.h5`` in a sweep's journal was deleted when the sweep ended),
    for full and summary-only sweeps: the user's files (named like case files, temporary files, a
    real HDF5 result, text) are put in the journal while the sweep is paused with its output open,
    or after the sweep was killed (then ``--resume``); the sweep completes (exit 0) with the
    uninterrupted sweep's cases, the user's files are left as they were, and so is the folder,
    holding them alone. Among them, a case file auvsim signed in another sweep's journal, copied
    in: it is not this journal's (its id differs), so it is neither imported nor removed."""
    sp = sweep_scenario(tmp_path)
    flag = ["--summary-only"] if summary_only else []
    journal = tmp_path / "o.h5.journal"
    proc = start("sweep", sp, "-o", "o.h5", *SWEEP, *flag, cwd=tmp_path)
    if when == "while-it-runs":
        with paused(proc, (journal / "writing").is_file, "the sweep's output was open", wait_until):
            before = _put_user_files(journal, result_file, other_case)
        ok(finish(proc))
    else:
        with paused(
            proc,
            lambda: len(list(journal.glob("c*.h5"))) >= 3 or journaled(journal) >= 3,
            "cases were journaled",
            wait_until,
        ):
            kill(proc)
        before = _put_user_files(journal, result_file, other_case)
        ok(run("sweep", sp, "-o", "o.h5", *SWEEP, *flag, "--resume", cwd=tmp_path))
    assert rows(tmp_path / "o.h5") == reference_rows
    assert snapshot(*before) == before
    assert sorted(os.listdir(journal)) == sorted([*USER_FILES, *EXTRA])


def test_a_users_file_under_a_case_files_name_is_refused(tmp_path, wait_until):
    """A user's file under the very name of a case's journal file (put while the sweep is paused):
    when that case finishes, the sweep stops with exit 2 naming the file (it never replaces it);
    the finished cases are kept; once the file is moved away ``--resume`` completes."""
    sp = sweep_scenario(tmp_path)
    spec = sw.load_sweep(sp, "0:7:1", [], None)
    last = sw.expand(spec)[-1].key  # one worker: the cases run in order
    journal = tmp_path / "o.h5.journal"
    proc = start("sweep", sp, "-o", "o.h5", *SWEEP, cwd=tmp_path)
    with paused(proc, (journal / "writing").is_file, "the sweep's output was open", wait_until):
        (journal / f"{last}.h5").write_bytes(b"mine")
    exit2(finish(proc), f"{last}.h5", "auvsim did not write")
    assert (journal / f"{last}.h5").read_bytes() == b"mine"
    (journal / f"{last}.h5").rename(tmp_path / "moved.h5")
    ok(run("sweep", sp, "-o", "o.h5", *SWEEP, "--resume", cwd=tmp_path))
    assert len(rows(tmp_path / "o.h5")) == 8 and not journal.exists()


@pytest.mark.parametrize(
    "name",
    ["c1.h5"]
    + [
        pytest.param(n, marks=THOROUGH)
        for n in ("writing", "manifest.json", "cases.sqlite", "cases.sqlite-wal", "cases.log", ".c0000000000000000.tmp")
    ],
)
def test_a_folder_auvsim_did_not_make_is_refused_when_it_holds_a_journal_name(tmp_path, name):
    """``OUT.journal`` made by someone else (no auvsim manifest in it) that holds a file under a
    name the journal uses: exit 2 naming it, before any case; nothing in it touched."""
    journal = tmp_path / "o.h5.journal"
    journal.mkdir()
    (journal / name).write_text("mine")
    before = snapshot(journal, journal / name)
    exit2(
        refused("sweep", sweep_scenario(tmp_path), "-o", "o.h5", *SWEEP, "--summary-only", cwd=tmp_path),
        "o.h5.journal",
        name,
        "auvsim did not make",
    )
    assert snapshot(journal, journal / name) == before and not (tmp_path / "o.h5").exists()


@THOROUGH
def test_a_users_file_as_the_log_or_marker_of_an_auvsim_journal_is_refused(tmp_path, wait_until):
    """An auvsim journal (a killed summary-only sweep) whose database, its WAL, or whose marker a
    user replaced by a file of their own, or beside which they put auvsim 0.2's log of their own:
    ``--resume`` is exit 2 naming it, and the file is left."""
    sp = sweep_scenario(tmp_path)
    journal = tmp_path / "o.h5.journal"
    proc = start("sweep", sp, "-o", "o.h5", *SWEEP, "--summary-only", cwd=tmp_path)
    with paused(proc, lambda: journaled(journal) >= 1, "a case was journaled", wait_until):
        kill(proc)
    for name in ("cases.sqlite", "cases.sqlite-wal", "cases.log", "writing"):
        mine = journal / name
        kept = mine.with_name(name + ".auvsim")
        if mine.exists():
            mine.rename(kept)
        mine.write_text("mine")
        exit2(refused("sweep", sp, "-o", "o.h5", *SWEEP, "--summary-only", "--resume", cwd=tmp_path), name, "not the")
        assert mine.read_text() == "mine"
        mine.unlink()
        if kept.exists():
            kept.rename(mine)
    ok(run("sweep", sp, "-o", "o.h5", *SWEEP, "--summary-only", "--resume", cwd=tmp_path))
    assert len(rows(tmp_path / "o.h5")) == 8


# == 3. names two outputs share ==================================================================
@pytest.mark.parametrize("attempts", [1, pytest.param(3, marks=THOROUGH)])
def test_sweeps_on_b_and_b_journal_at_once(tmp_path, attempts):
    """The issue's example (``sweep -o b`` and ``sweep -o b.journal`` together ended one with exit 1,
    NotADirectoryError), both real processes started at once, once (three times in the thorough
    profile): exactly one exits 0, the other exit 2 naming b.journal; never 1; the winner's output
    is complete."""
    sp = sweep_scenario(tmp_path)
    for attempt in range(attempts):
        procs = {name: start("sweep", sp, "-o", name, *SWEEP, cwd=tmp_path) for name in ("b", "b.journal")}
        outs = {name: finish(p) for name, p in procs.items()}
        codes = sorted(o.code for o in outs.values())
        assert codes == [0, 2], {n: (o.code, o.err) for n, o in outs.items()}
        (winner,) = [n for n, o in outs.items() if o.code == 0]
        (loser,) = [n for n, o in outs.items() if o.code == 2]
        exit2(outs[loser], "b.journal")
        assert len(rows(tmp_path / winner)) == 8
        (tmp_path / winner).unlink()
        assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"], attempt


def _held(out: Path, point: str):
    """When a sweep on ``out`` has reached ``point``: its locks are taken, its output is open, or it
    has added its third case."""
    journal = out.with_name(out.name + ".journal")
    if point == "locked":
        return lambda: lock_pid(out.with_name(out.name + ".journal.lock")) is not None
    if point == "open":
        return (journal / "writing").is_file
    return lambda: len(list(journal.glob("c*.h5"))) >= 3


@pytest.mark.parametrize(
    "first, point",
    [
        pytest.param(f, pt, marks=() if (f, pt) == ("b", "open") else THOROUGH)
        for f in ("b", "b.journal")
        for pt in ("locked", "open", "third-case")
    ],
)
def test_sweeps_on_b_and_b_journal_with_one_paused(tmp_path, wait_until, first, point):
    """``sweep -o b`` and ``sweep -o b.journal`` with the first paused once it holds its locks, has
    its output open, or has added its third case: the second is refused with exit 2 naming
    b.journal and touches nothing; the first then completes."""
    sp = sweep_scenario(tmp_path)
    second = "b.journal" if first == "b" else "b"
    proc = start("sweep", sp, "-o", first, *SWEEP, cwd=tmp_path)
    with paused(proc, _held(tmp_path / first, point), f"the first sweep was {point}", wait_until):
        names = sorted(os.listdir(tmp_path))
        exit2(refused("sweep", sp, "-o", second, *SWEEP, cwd=tmp_path), "b.journal")
        assert sorted(os.listdir(tmp_path)) == names
    ok(finish(proc))
    assert len(rows(tmp_path / first)) == 8
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["s.yaml", first])


@pytest.mark.parametrize("point", [pytest.param("locked", marks=THOROUGH), "open"])
def test_outputs_on_a_running_sweeps_names_are_refused(tmp_path, wait_until, point):
    """While ``sweep -o b`` is paused once it holds its locks (its journal may not exist yet) or with
    its output open: ``run -o b.journal`` (also --force) is refused (the journal's name is locked,
    or it is the journal's folder); with the output open, so are outputs inside its journal
    (``b.journal/writing``, ``b.journal/manifest.json``, ``b.journal/x.h5``), named like its lock
    (``b.lock``) or like a temporary file (``.b.tmp-PID``); nothing of the sweep is touched and it
    completes. After a kill of the sweep, ``run -o b.journal`` is refused as a folder."""
    sp = sweep_scenario(tmp_path)
    journal = tmp_path / "b.journal"
    proc = start("sweep", sp, "-o", "b", *SWEEP, cwd=tmp_path)
    with paused(proc, _held(tmp_path / "b", point), f"the sweep was {point}", wait_until):
        for extra in ([], ["--force"]):
            err = exit2(refused("run", sp, "-o", "b.journal", *extra, "-q", cwd=tmp_path), "b.journal")
            assert f"in use by another auvsim process (pid {proc.pid}" in err or "is a directory" in err, err
        if point == "open":
            marker = snapshot(journal / "writing", journal / "manifest.json", tmp_path / "b.lock")
            for target, words in (
                ("b.journal/writing", ("inside the journal folder",)),
                ("b.journal/manifest.json", ("inside the journal folder",)),
                ("b.journal/x.h5", ("inside the journal folder",)),
                ("b.lock", ("lock file of another auvsim output",)),
                (f".b.tmp-{proc.pid}", ("temporary files",)),
            ):
                exit2(refused("run", sp, "-o", target, "--force", "-q", cwd=tmp_path), target.split("/")[-1], *words)
            assert snapshot(*marker) == marker
            assert not (journal / "x.h5").exists() and not list(tmp_path.glob(".b.tmp-*"))
    ok(finish(proc))
    assert len(rows(tmp_path / "b")) == 8 and not journal.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b", "s.yaml"]
    if point == "open":
        (tmp_path / "b").unlink()
        proc = start("sweep", sp, "-o", "b", *SWEEP, cwd=tmp_path)
        with paused(proc, lambda: len(list(journal.glob("c*.h5"))) >= 1, "a case was journaled", wait_until):
            kill(proc)
        exit2(refused("run", sp, "-o", "b.journal", "--force", "-q", cwd=tmp_path), "b.journal", "is a directory")


def test_a_users_file_under_the_temporary_name_is_never_truncated(tmp_path, cli):
    """A user's file named like this process' temporary file of the output (``.r.h5.tmp-PID``, in
    process so that the pid is known): the run writes under the next free name and leaves it."""
    sp = scenario(tmp_path)
    mine = tmp_path / f".r.h5.tmp-{os.getpid()}"
    mine.write_text("mine")
    res = cli("run", sp, "-o", tmp_path / "r.h5", "-q")
    assert res.exit_code == 0, res.stderr
    assert mine.read_text() == "mine" and (tmp_path / "r.h5").is_file()
    assert sorted(p.name for p in tmp_path.glob(".r.h5.tmp-*")) == [mine.name]


def test_a_users_unreadable_file_is_not_replaced_by_a_rebuild(tmp_path, wait_until):
    """A sweep killed with its output open, the user's own ``o.h5.unreadable`` beside it: ``--resume``
    sets the untrusted output aside as ``o.h5.unreadable.2`` and leaves the user's file."""
    sp = sweep_scenario(tmp_path)
    (tmp_path / "o.h5.unreadable").write_text("mine")
    proc = start("sweep", sp, "-o", "o.h5", *SWEEP, cwd=tmp_path)
    with paused(
        proc, lambda: len(list((tmp_path / "o.h5.journal").glob("c*.h5"))) >= 1, "a case was journaled", wait_until
    ):
        kill(proc)
    res = run("sweep", sp, "-o", "o.h5", *SWEEP, "--resume", cwd=tmp_path)
    ok(res)
    assert "the old file is o.h5.unreadable.2" in res.err
    assert (tmp_path / "o.h5.unreadable").read_text() == "mine"
    with h5py.File(tmp_path / "o.h5.unreadable.2", "r") as f:
        assert f.attrs["kind"] == "sweep"
