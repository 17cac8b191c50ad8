"""Issue 12, reliability under real conditions: real processes, real files, real signals.

Each family of docs/robustness.md has its tests here. A check of an exit code, a message or the
files left on disk runs the ``auvsim`` command in-process (the ``cmd`` fixture: typer's CliRunner
on ``auvsim.app.cli.app``, the commands, the error mapping and the exit codes of the ``auvsim``
script, in the test's ``tmp_path`` with the consoles a piped process gets). A real
``python -m auvsim`` child process (with this tree on PYTHONPATH) runs where the process is the
point: an output locked by another process, two writers at once, signals and kills, helper
processes that must die with their sweep, a sweep process that meets a full disk on a real tmpfs.

No check waits on a clock: a test waits on progress (conftest's ``wait_until``: a file, a lock,
a process), and a hang is ended by pytest-timeout (``timeout`` in pyproject.toml). Where a test
needs two writers to overlap, the process holding the output's lock is paused there (SIGSTOP)
until the other writer has been refused, so the overlap is certain however slow the machine.
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import subprocess
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from small_scenario import SMALL

ROOT = Path(__file__).resolve().parents[1]
VEHICLE = ROOT / "auvsim" / "data" / "remus100.yaml"
LIFELINE = "AUVSIM_LIFELINE_PARENT"  # auvsim.app.sweep.lifeline.ENV


def env() -> dict:
    """The environment of every child process: this tree first on its path, and none of what would
    change a child's behaviour or output whatever the machine: ``AUVSIM_LIFELINE_PARENT``, which an
    in-process sweep sets in this process (it names this process as the sweep; a child sweep starts
    from a clean environment, as from a shell), and the interpreter's own switches that print more
    (PYTHONWARNINGS, PYTHONDEVMODE) or wait for a terminal (PYTHONINSPECT)."""
    e = dict(os.environ)
    for var in (LIFELINE, "PYTHONWARNINGS", "PYTHONDEVMODE", "PYTHONINSPECT"):
        e.pop(var, None)
    e["PYTHONPATH"] = str(ROOT) + (os.pathsep + e["PYTHONPATH"] if e.get("PYTHONPATH") else "")
    return e


def _start(*args, cwd):
    """Start ``python -m auvsim ARGS`` in ``cwd`` (pipes for its output). A test waits for it on
    progress, never with a timeout: a hang is ended by pytest-timeout."""
    return subprocess.Popen(
        [sys.executable, "-m", "auvsim", *map(str, args)],
        cwd=cwd,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
    )


@dataclass
class Outcome:
    """What a command gave, in-process or as a process: exit code, stdout and stderr as text."""

    code: int
    out: str
    err: str


def outcome(res) -> Outcome:
    """An :class:`Outcome` from a completed process, a CliRunner result or an Outcome."""
    if isinstance(res, Outcome):
        return res
    if isinstance(res, subprocess.CompletedProcess):

        def text(b):
            return b.decode("utf-8", "backslashreplace") if isinstance(b, bytes) else (b or "")

        return Outcome(res.returncode, text(res.stdout), text(res.stderr))
    err = res.stderr
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        # an exception that escaped the command: the interpreter would print its traceback (exit 1)
        err += "".join(traceback.format_exception(res.exception))
    return Outcome(res.exit_code, res.stdout, err)


@pytest.fixture
def cmd(cli, monkeypatch, tmp_path):
    """``cmd(*args) -> Outcome``: the ``auvsim`` command in-process (conftest's ``cli``) as the
    child processes run it: in ``tmp_path`` (relative names land there), with consoles made afresh
    for this test with the 80 columns and no colour of a piped process, whatever the terminal or
    an earlier test left."""
    from auvsim.app import cli as cli_module

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("COLUMNS", "80")
    for console in (cli_module.out, cli_module.err):
        monkeypatch.setattr(console, "_console", None)
    return lambda *args: outcome(cli(*args))


@pytest.fixture
def cmd_all_stderr(cmd, capfd, monkeypatch):
    """``cmd``, with everything else that a process' stderr would show added to ``err``: what
    reached file descriptor 2 (HDF5 and other C libraries) and each exception a finaliser
    ignored ("Exception ignored in ..."), collected right after the command."""
    ignored = []
    monkeypatch.setattr(sys, "unraisablehook", ignored.append)

    def run(*args) -> Outcome:
        capfd.readouterr()
        res = cmd(*args)
        gc.collect()  # what the command left for the garbage collector is finalised now
        extra = capfd.readouterr().err + "".join(
            f"Exception ignored in: {u.object!r}\n{u.exc_type.__name__}: {u.exc_value}\n" for u in ignored
        )
        return Outcome(res.code, res.out, res.err + extra)

    return run


@pytest.fixture
def no_work(monkeypatch):
    """A run's simulation and a sweep's cases fail at once if they start: a refusal that must come
    before any work fails on the spot (exit 1) if the work starts, instead of after hours."""
    from auvsim.app import runner
    from auvsim.app.sweep.executors import LocalExecutor

    def started(*args, **kw):
        raise AssertionError("the work started")

    monkeypatch.setattr(runner, "_simulate", started)
    monkeypatch.setattr(LocalExecutor, "run", started)


def scenario(tmp_path: Path, name="s.yaml", **changes) -> Path:
    """Write :data:`SMALL` with top-level ``changes`` (a value None removes the key)."""
    d = yaml.safe_load(yaml.safe_dump(SMALL))
    for k, v in changes.items():
        if v is None:
            d.pop(k, None)
        else:
            d[k] = v
    p = tmp_path / name
    p.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    return p


def exit2(res, *words):
    """Exit code 2, no traceback, every word in the message, no raw control character."""
    o = outcome(res)
    assert o.code == 2, (o.code, o.err, o.out[-2000:])
    assert "Traceback" not in o.err
    for w in words:
        assert w in o.err, (w, o.err)
    assert "\x1b" not in o.err and "\x00" not in o.err
    return o.err


def ok(res) -> Outcome:
    """Exit code 0."""
    o = outcome(res)
    assert o.code == 0, (o.code, o.err, o.out[-2000:])
    return o


def _lock_pid(lock: Path) -> int | None:
    """The pid written in an output's lock file, on its line ``pid N`` after the signature (None: no
    lock file, or no pid in it yet)."""
    import re

    try:
        text = lock.read_text()
    except OSError:
        return None
    m = re.fullmatch(r"auvsim output lock\npid ([0-9]+)\n", text)
    return int(m.group(1)) if m else None


# -- 1. exit 2 where 2 is right; no markup or control sequences from input ------------------------
def test_vehicle_inertia_1e308_is_exit_2(tmp_path, cmd):
    text = VEHICLE.read_text().replace("inertia_MI: [[31.41, 0.0, 0.0]", "inertia_MI: [[1.0e+308, 0.0, 0.0]")
    text = text.replace("[0.0, 65.98, 1.93]", "[0.0, 1.0e+308, 1.93]")
    (tmp_path / "veh.yaml").write_text(text)
    exit2(cmd("run", scenario(tmp_path, vehicle="veh.yaml"), "-o", "o.h5", "-q"), "veh.yaml")
    assert not (tmp_path / "o.h5").exists()


def test_profile_heights_1e308_is_exit_2(tmp_path, cmd):
    (tmp_path / "p.csv").write_text("distance_m,height_m\n0,0\n10,1e308\n20,-1e308\n30,0\n")
    sp = scenario(tmp_path, seafloor={"model": "profile", "csv": "p.csv"})
    exit2(cmd("run", sp, "-o", "o.h5", "-q"), "p.csv")


@pytest.mark.parametrize("name", ["veh\x00.yaml", "veh\udcff.yaml", "\x1b[31mred.yaml"])
def test_odd_vehicle_file_names_are_exit_2_and_escaped(tmp_path, cmd, name):
    err = exit2(cmd("run", scenario(tmp_path, vehicle=name), "-o", "o.h5", "-q"), "vehicle")
    assert "\\x" in err or "\\u" in err


def test_nul_in_profile_name_is_exit_2(tmp_path, cmd):
    sp = scenario(tmp_path, seafloor={"model": "profile", "csv": "p\x00.csv"})
    exit2(cmd("run", sp, "-o", "o.h5", "-q"), "seafloor.csv")


def test_control_characters_in_output_name_are_escaped(tmp_path, cmd):
    res = ok(cmd("run", scenario(tmp_path), "-o", "o\x1b[2Jx.h5", "-q"))
    assert "\x1b[2J" not in res.out and "\\x1b[2J" in res.out


def test_huge_worker_count_is_exit_2(tmp_path, cmd):
    exit2(
        cmd("sweep", scenario(tmp_path), "--offsets", "0:1:1", "--workers", "2147483647", "-o", "w.h5", "-q"),
        "--workers",
    )


def test_journal_that_is_a_file_is_exit_2(tmp_path, cmd):
    (tmp_path / "w.h5.journal").write_text("my notes")
    exit2(cmd("sweep", scenario(tmp_path), "--offsets", "0:1:1", "--workers", "1", "-o", "w.h5", "-q"), "w.h5.journal")
    assert (tmp_path / "w.h5.journal").read_text() == "my notes"


def test_markup_in_a_swept_value(tmp_path, cmd):
    res = ok(
        cmd(
            "sweep",
            scenario(tmp_path),
            "--offsets",
            "0:1:1",
            "--set",
            "description=[/],x",
            "--workers",
            "1",
            "-o",
            "w.h5",
            "-q",
        )
    )
    assert "[/]" in res.out
    ok(cmd("report", "w.h5", "--format", "md", "-o", "rep"))
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| \\[/\\] |" in md


def test_textsafe_helpers():
    from auvsim.core.textsafe import markup_safe, md_cell, printable

    assert printable("a\x1b[31m\x00\udcff\u009b") == "a\\x1b[31m\\x00\\udcff\\x9b"
    assert printable("a\nb") == "a\nb" and printable("a\nb", newlines=False) == "a\\x0ab"
    assert markup_safe("[/]") == "\\[/]"
    assert md_cell("a|b\n*c*") == "a\\|b\\\\x0a\\*c\\*"


# -- 2. results that mean nothing -------------------------------------------------------------------
def _summary(h5: Path) -> dict:
    import h5py

    with h5py.File(h5, "r") as f:
        return {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f["summary"].attrs.items()}


def _run_fig2(cmd, tmp_path, name: str, *edits) -> dict:
    """Run fig. 2's scenario with its text edited (``(old, new)`` pairs); return the summary."""
    text = (ROOT / "scenarios" / "paper" / "fig2_lti_const_20m.yaml").read_text()
    for old, new in edits:
        text = text.replace(old, new)
    (tmp_path / name).write_text(text)
    ok(cmd("run", name, "-o", "o.h5", "-q"))
    return _summary(tmp_path / "o.h5")


def test_every_qp_failing_is_unreliable_not_converged(tmp_path, cmd):
    s = _run_fig2(cmd, tmp_path, "dt10.yaml", ("dt_s: 0.2", "dt_s: 10"), ("duration_s: 250", "duration_s: 100"))
    assert s["verdict"] == "unreliable" and s["qp_failure_share"] == 1.0
    assert s["reliability"].startswith("unreliable (QP failures 100%")
    from auvsim.results.metrics import is_converged

    assert not is_converged(s["verdict"])


def test_gated_measurements_are_flagged(tmp_path, cmd):
    s = _run_fig2(cmd, tmp_path, "alt0.yaml", ("std_m: 0.05", "std_m: 0"), ("duration_s: 250", "duration_s: 60"))
    assert s["rejected_share"] > 0.2 and s["verdict"] == "unreliable"
    assert "measurements rejected" in s["reliability"]


def test_vacuous_rules_are_flagged(tmp_path, cmd):
    sp = scenario(tmp_path, initial={"offset_m": 0.5}, metrics={"settle_band_m": 1.0, "hold_s": 10.0})
    ok(cmd("run", sp, "-o", "o.h5", "-q"))
    rel = _summary(tmp_path / "o.h5")["reliability"]
    assert rel.startswith("vacuous (") and "settle band 1 m >= |initial offset| 0.5 m" in rel and "hold 10 s" in rel


def test_zero_offset_is_not_vacuous():
    import numpy as np

    from auvsim.results.metrics import MetricSpec, summarise

    n = 50
    t = np.arange(n) * 0.2
    spec = MetricSpec(0.2, n * 0.2, 50.0, 0.5, 1.0, 1.0, initial_offset_m=0.0)
    s = summarise(
        t,
        np.zeros((n, 6)),
        np.zeros(n),
        np.ones(n, dtype=np.int32),
        np.zeros(n),
        np.zeros(n),
        "completed",
        n * 0.2,
        "",
        spec,
        np.zeros(n, dtype=np.int8),
    )
    assert s["reliability"] == "reliable" and s["verdict"] == "converged"
    s = summarise(
        t,
        np.zeros((n, 6)),
        np.zeros(n),
        np.full(n, 2, dtype=np.int32),
        np.zeros(n),
        np.zeros(n),
        "completed",
        n * 0.2,
        "",
        spec,
        np.zeros(n, dtype=np.int8),
    )
    assert s["verdict"] == "unreliable" and s["qp_failure_share"] == 1.0


def test_duplicate_yaml_key_is_an_error_at_its_line(tmp_path, cmd):
    text = yaml.safe_dump(SMALL, sort_keys=False) + "controller: {model: ltv}\n"
    (tmp_path / "d.yaml").write_text(text)
    line = text.count("\n")
    exit2(cmd("run", "d.yaml", "-q"), "d.yaml", f"line {line}", "duplicate key 'controller'")


def test_yaml_merge_keys_are_not_duplicates():
    from auvsim.core import yamlsafe

    assert yamlsafe.load("x: &x {a: 1}\ny:\n  <<: *x\n  a: 2\n") == {"x": {"a": 1}, "y": {"a": 2}}


# -- 3. the work bound --------------------------------------------------------------------------------
HUGE = {
    "duration_s": 1.0e6,
    "controller": {"model": "ltv", "horizon_steps": 500, "sqp_iterations": 50, "weights": {"mode": "constant"}},
    "simulation": {"substeps": 1000},
}
WORK_KEYS = (
    "controller.horizon_steps",
    "controller.sqp_iterations",
    "simulation.substeps",
    "duration_s",
    "--allow-long",
)


def test_run_above_the_work_bound_is_refused(tmp_path, cmd, no_work):
    err = exit2(cmd("run", scenario(tmp_path, **HUGE), "-o", "o.h5", "-q"), *WORK_KEYS)
    assert not (tmp_path / "o.h5").exists() and "1.25e+14" in err


def test_sweep_above_the_work_bound_is_refused(tmp_path, cmd, no_work):
    # each case is below the bound, all of them together are not
    sp = scenario(tmp_path, duration_s=2000.0, simulation={"substeps": 1000})
    exit2(
        cmd("sweep", sp, "--offsets", "-40:60:1", "--seeds", "20", "-o", "w.h5", "-q"),
        "over 2020 cases",
        "--allow-long",
    )
    assert not (tmp_path / "w.h5").exists()


def test_work_estimate_and_allow_long():
    from auvsim.app.workbound import WORK_BOUND, check_work, scenario_work
    from auvsim.core.errors import ScenarioError
    from auvsim.scenario import scenario_from_dict

    d = yaml.safe_load(yaml.safe_dump(SMALL))
    d.update(HUGE)
    sc = scenario_from_dict(d, "huge.yaml")
    assert scenario_work(sc) == 5_000_000 * 500 * 50 * 1000
    with pytest.raises(ScenarioError, match="huge.yaml: the estimated work"):
        check_work(sc, "huge.yaml", allow_long=False)
    assert check_work(sc, "huge.yaml", allow_long=True) > WORK_BOUND
    small = scenario_from_dict(yaml.safe_load(yaml.safe_dump(SMALL)), "small.yaml")
    assert scenario_work(small) == 20 * 10 * 1 * 10
    assert check_work(small, "small.yaml", allow_long=False, cases=1000) == 2_000_000


# -- 4. paths: only regular files auvsim created ------------------------------------------------------
@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    """A small real results file (written once for the module, by ``auvsim run`` in-process)."""
    from typer.testing import CliRunner

    from auvsim.app.cli import app

    d = tmp_path_factory.mktemp("runfile")
    ok(CliRunner().invoke(app, ["run", str(scenario(d)), "-o", str(d / "r.h5"), "-q"]))
    return d / "r.h5"


@pytest.mark.parametrize("kind", ["fifo", "device", "symlink"])
def test_output_that_is_not_a_regular_file_is_refused(tmp_path, cmd, kind):
    import stat

    out = tmp_path / "out.h5"
    if kind == "fifo":
        os.mkfifo(out)
    elif kind == "device":
        try:
            os.mknod(out, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # a /dev/null of our own
        except PermissionError:
            pytest.skip("mknod of a character device is not permitted here")
    else:
        (tmp_path / "target").write_text("keep")
        out.symlink_to(tmp_path / "target")
    before = os.lstat(out)
    exit2(cmd("run", scenario(tmp_path), "-o", out, "--force", "-q"), "not a regular file")
    after = os.lstat(out)
    assert (after.st_ino, after.st_mode) == (before.st_ino, before.st_mode)
    exit2(cmd("sweep", scenario(tmp_path), "--offsets", "0:1:1", "-o", out, "--force", "-q"), "not a regular file")


@pytest.mark.parametrize("which", ["scenario", "vehicle", "csv"])
def test_output_that_is_an_input_is_refused(tmp_path, cmd, which):
    (tmp_path / "veh.yaml").write_text(VEHICLE.read_text())
    (tmp_path / "p.csv").write_text("distance_m,height_m\n0,0\n10,1\n20,0\n30,1\n")
    sp = scenario(tmp_path, vehicle="veh.yaml", seafloor={"model": "profile", "csv": "p.csv"})
    target = {"scenario": sp, "vehicle": tmp_path / "veh.yaml", "csv": tmp_path / "p.csv"}[which]
    before = target.read_bytes()
    exit2(cmd("run", sp, "-o", target, "--force", "-q"), "is an input")
    assert target.read_bytes() == before


def test_symlinked_journal_is_refused_and_not_followed(tmp_path, cmd):
    keep = tmp_path / "keep"
    keep.mkdir()
    (keep / "c0000000000000000.h5").write_text("mine")
    (tmp_path / "w.h5.journal").symlink_to(keep)
    exit2(
        cmd("sweep", scenario(tmp_path), "--offsets", "0:1:1", "--workers", "1", "-o", "w.h5", "--force", "-q"),
        "symbolic link",
    )
    assert (keep / "c0000000000000000.h5").read_text() == "mine"


def test_completed_sweep_leaves_foreign_journal_files(tmp_path, cmd):
    sp = scenario(tmp_path)
    (tmp_path / "w.h5.journal").mkdir()
    (tmp_path / "w.h5.journal" / "notes.txt").write_text("mine")
    ok(cmd("sweep", sp, "--offsets", "0:1:1", "--workers", "1", "-o", "w.h5", "-q"))
    assert (tmp_path / "w.h5.journal" / "notes.txt").read_text() == "mine"
    assert not list((tmp_path / "w.h5.journal").glob("c*.h5"))


def test_resume_on_a_foreign_file_renames_nothing(tmp_path, cmd):
    (tmp_path / "notes.txt").write_text("my notes")
    exit2(
        cmd("sweep", scenario(tmp_path), "--offsets", "0:1:1", "--workers", "1", "-o", "notes.txt", "--resume", "-q"),
        "notes.txt",
        "not an auvsim sweep file",
    )
    assert (tmp_path / "notes.txt").read_text() == "my notes"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "s.yaml"]


@pytest.mark.parametrize("length", [250, 300])
def test_overlong_output_name_fails_before_any_work(tmp_path, cmd, no_work, length):
    name = "a" * (length - 3) + ".h5"
    exit2(cmd("run", scenario(tmp_path, duration_s=3000.0), "-o", name, "-q"), "too long")
    exit2(cmd("sweep", scenario(tmp_path, duration_s=3000.0), "--offsets", "0:1:1", "-o", name, "-q"), "too long")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]


def test_external_link_to_a_fifo_does_not_hang_report(tmp_path, cmd, run_file):
    import shutil

    import h5py

    f5 = tmp_path / "linked.h5"
    shutil.copy(run_file, f5)
    os.mkfifo(tmp_path / "fifo.h5")
    with h5py.File(f5, "a") as f:
        f["plant/extra"] = h5py.ExternalLink(str(tmp_path / "fifo.h5"), "/x")
    exit2(cmd("report", f5, "-o", tmp_path / "rep"), "external link")
    from auvsim.results.runfile import ResultsError, open_results

    with pytest.raises(ResultsError, match="external link"):
        open_results(f5)


# -- 5. two writers ------------------------------------------------------------------------------------
@pytest.mark.parametrize("second", ["sweep", pytest.param("resume", marks=pytest.mark.thorough), "run"])
def test_second_writer_is_refused_naming_the_first(tmp_path, cmd, wait_until, second):
    """A second writer (in-process) while a first sweep, a real process, writes the output: refused
    naming the first's pid, the first's output not renamed, and the first completes. The first is
    paused (SIGSTOP) from the moment its output is open for writing until the second is refused."""
    import h5py

    sp = scenario(tmp_path)
    lock, writing = tmp_path / "w.h5.lock", tmp_path / "w.h5.journal" / "writing"
    first = _start("sweep", sp, "--offsets", "0:10:1", "--workers", "1", "-o", "w.h5", "-q", cwd=tmp_path)
    try:
        wait_until(
            lambda: _lock_pid(lock) == first.pid and writing.exists(),
            first,
            "the first sweep held the lock with its output open",
        )
        first.send_signal(signal.SIGSTOP)
        assert first.poll() is None and _lock_pid(lock) == first.pid, "the first sweep ended before it was paused"
        args = {
            "sweep": ["sweep", sp, "--offsets", "0:10:1", "--workers", "1", "--force"],
            "resume": ["sweep", sp, "--offsets", "0:10:1", "--workers", "1", "--resume"],
            "run": ["run", sp, "--force"],
        }[second]
        err = exit2(cmd(*args, "-o", "w.h5", "-q"), "in use by another auvsim process", f"pid {first.pid}")
        assert "w.h5" in err
        assert not (tmp_path / "w.h5.unreadable").exists()
    finally:
        first.send_signal(signal.SIGCONT)
        out, errb = first.communicate()
    assert first.returncode == 0, errb
    assert not lock.exists()
    with h5py.File(tmp_path / "w.h5", "r") as f:
        assert f.attrs["complete"] and f["cases"].shape[0] == 11


def test_two_concurrent_runs_never_both_succeed(tmp_path, wait_until):
    """Two real ``auvsim run`` processes started at once on one output. Whichever takes the output's
    lock first is paused there (SIGSTOP) until the other has ended, so that they overlap on any
    machine: the other is refused (exit 2) naming it, then it completes; never both succeed. (A
    run, 1000 steps of 1000 sub-steps, holds the lock long enough to be seen holding it.)"""
    sp = scenario(tmp_path, duration_s=200.0, simulation={"substeps": 1000})
    lock = tmp_path / "r.h5.lock"
    runs = [_start("run", sp, "-o", "r.h5", "--force", "-q", cwd=tmp_path) for _ in range(2)]
    by_pid = {p.pid: p for p in runs}

    def one_holds_the_lock() -> bool:
        if all(p.poll() is not None for p in runs):
            pytest.fail(f"both runs ended (exit codes {[p.returncode for p in runs]}) before either held the lock")
        return _lock_pid(lock) in by_pid

    outs: dict = {}
    try:
        wait_until(one_holds_the_lock, what="one of the runs held the output's lock")
        first = by_pid[_lock_pid(lock)]
        first.send_signal(signal.SIGSTOP)
        assert first.poll() is None and _lock_pid(lock) == first.pid, (
            "the run holding the lock ended before it was paused"
        )
        (other,) = [p for p in runs if p is not first]
        outs[other.pid] = other.communicate()
    finally:
        for p in runs:
            p.send_signal(signal.SIGCONT)
        for p in runs:
            if p.pid not in outs:
                outs[p.pid] = p.communicate()
    assert first.returncode == 0, outs[first.pid][1]
    exit2(
        subprocess.CompletedProcess(other.args, other.returncode, *outs[other.pid]),
        "in use by another auvsim process",
        f"pid {first.pid}",
    )
    assert (tmp_path / "r.h5").is_file() and not lock.exists()


def test_stale_lock_of_a_dead_process_is_taken_over(tmp_path, cmd):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / "r.h5.lock").write_text(f"{dead.pid}\n")
    ok(cmd("run", scenario(tmp_path), "-o", "r.h5", "-q"))
    assert not (tmp_path / "r.h5.lock").exists()


def test_lock_in_process():
    import tempfile

    from auvsim.results.outlock import lock_path, output_lock
    from auvsim.results.runfile import OutputError

    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "o.h5"
        with output_lock(out):
            assert lock_path(out).read_text() == f"auvsim output lock\npid {os.getpid()}\n"  # signed, then the pid
            with pytest.raises(OutputError, match=f"pid {os.getpid()}"), output_lock(out):
                pass
        assert not lock_path(out).exists()


# -- 6. a full disk (a real tmpfs) ---------------------------------------------------------------------
@pytest.fixture
def small_disk(tmp_path):
    """``small_disk(size) -> Path``: a real tmpfs of ``size`` bytes mounted under ``tmp_path``
    (root only); ``grow(path, size)`` remounts it bigger. Unmounted at the end."""
    import shutil

    mounts = []
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("mounting a tmpfs needs root and mount(8)")

    def make(size: int) -> Path:
        d = tmp_path / f"disk{len(mounts)}"
        d.mkdir()
        res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)], capture_output=True)
        if res.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode().strip()}")
        mounts.append(d)
        return d

    yield make
    for d in mounts:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def grow(disk: Path, size: int) -> None:
    """Give the tmpfs ``disk`` more room (space is back)."""
    subprocess.run(["mount", "-o", f"remount,size={size}", str(disk)], check=True)


def helpers_of(pid: int) -> list[int]:
    """Processes started by the sweep ``pid`` (workers, resource trackers): every
    process whose environment names ``pid`` as its sweep (:mod:`auvsim.app.sweep.lifeline`)."""
    mark = f"{LIFELINE}={pid}".encode()
    out = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit() or int(p.name) == pid:
            continue
        try:
            if (
                mark in (p / "environ").read_bytes().split(b"\0")
                and (p / "stat").read_text().split(") ")[-1].split()[0] != "Z"
            ):
                out.append(int(p.name))
        except OSError:
            continue
    return out


def full_disk(res, disk: Path):
    """Exit 2, one line naming the disk's file and the cause, no h5py noise, nothing left but
    auvsim's journal."""
    err = exit2(res, "No space left on device")
    assert "Exception ignored" not in err and "Segmentation" not in err
    assert len(err.strip().splitlines()) == 1, err
    left = sorted(p.name for p in disk.iterdir())
    assert all(n.endswith(".journal") for n in left), left
    return err


# sizes at which the run file (about 75 KB) fails at its creation, half way and near its end;
# in-process, with whatever reached fd 2 and every exception ignored in a finaliser in the message
@pytest.mark.parametrize("size", [8 << 10, 40 << 10, 72 << 10])
def test_run_to_a_full_disk_is_exit_2(tmp_path, small_disk, cmd_all_stderr, size):
    disk = small_disk(size)
    res = cmd_all_stderr("run", scenario(tmp_path, duration_s=30.0), "-o", disk / "r.h5", "-q")
    full_disk(res, disk)


def test_report_to_a_full_disk_is_exit_2(tmp_path, small_disk, cmd, cmd_all_stderr):
    sp = scenario(tmp_path, duration_s=30.0)
    ok(cmd("run", sp, "-o", "r.h5", "-q"))
    disk = small_disk(48 << 10)
    res = cmd_all_stderr("report", "r.h5", "-o", disk / "rep")
    full_disk(res, disk)


@pytest.mark.parametrize("size", [8 << 10, 400 << 10])
def test_sweep_to_a_full_disk_is_exit_2_and_resumes(tmp_path, small_disk, cmd, wait_until, size):
    """A real sweep process (two workers) meets the full disk: exit 2 with one line, nothing left
    but the journal, no helper process left behind. Once there is space, ``--resume`` (in-process)
    gives exactly the cases of an uninterrupted sweep (in-process)."""
    import h5py

    sp = scenario(tmp_path, duration_s=30.0)
    disk = small_disk(size)
    args = ["sweep", sp, "--offsets", "0:10:1", "--workers", "2", "-o", disk / "s.h5", "-q"]
    first = _start(*args, cwd=tmp_path)
    _, errb = first.communicate()
    err = full_disk(subprocess.CompletedProcess(args, first.returncode, b"", errb), disk)
    # no worker or tracker left behind: each held the sweep's stderr, so at its EOF each
    # has closed it; what is left is the kernel ending them (a helper that stays is a hang)
    wait_until(lambda: helpers_of(first.pid) == [], what="the sweep's helper processes ended")
    if size < 64 << 10:  # the output could not even be created: nothing to resume
        assert "no case had finished" in err and list(disk.iterdir()) == []
        return
    assert "--resume completes the sweep" in err
    grow(disk, 16 << 20)
    ok(cmd(*args, "--resume"))
    ok(cmd(*args[:-3], "-o", tmp_path / "ref.h5", "-q"))

    def cases(path):
        with h5py.File(path, "r") as f:
            assert f.attrs["complete"]
            t = f["cases"][:]
        return sorted(zip(t["key"].tolist(), t["verdict"].tolist(), t["closed_loop_cost"].tolist()))

    assert cases(disk / "s.h5") == cases(tmp_path / "ref.h5")  # exactly the uninterrupted sweep's cases
    assert sorted(p.name for p in disk.iterdir()) == ["s.h5"]  # the journal is gone once complete


# -- 7. a killed parent -----------------------------------------------------------------------------
def _kill_all(proc, pids) -> None:
    """After a failed check: leave no process of the sweep behind for the next test."""
    for pid in [proc.pid, *pids]:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    proc.communicate()


@pytest.mark.parametrize(
    "sig",
    [
        "SIGKILL",
        "SIGTERM",
        pytest.param("SIGHUP", marks=pytest.mark.thorough),
        pytest.param("SIGINT", marks=pytest.mark.thorough),
    ],
)
def test_helpers_die_with_the_sweep(tmp_path, wait_until, sig):
    """Workers and resource trackers die with the sweep: a reader of the sweep's output
    (a pipe the workers inherited) sees its end, and then no helper is left. No clock: a helper that
    stays alive holds the pipe or stays in the process table, a hang that pytest-timeout ends."""
    sp = scenario(tmp_path, duration_s=4000.0)  # long cases: the sweep is still running when the signal comes
    proc = _start("sweep", sp, "--offsets", "0:10:1", "--workers", "2", "-o", "k.h5", "-q", cwd=tmp_path)
    helpers: list[int] = []
    errb = b""

    def started() -> bool:  # two workers, loky's resource tracker and multiprocessing's
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(
                f"the sweep ended (exit code {proc.returncode}) before its four helpers started: "
                f"{err.decode(errors='replace')[-3000:]} {out.decode(errors='replace')[-1000:]}"
            )
        return len(helpers_of(proc.pid)) >= 4 and (tmp_path / "k.h5.journal" / "writing").exists()

    try:  # the pool starts while the sweep checks its cases: the cases run once the output is open
        wait_until(started, what="the sweep's four helpers started and its output open")
        helpers = helpers_of(proc.pid)
        os.kill(proc.pid, getattr(signal, sig))
        _, errb = proc.communicate()  # EOF on both pipes: nobody holds them any more
        wait_until(lambda: helpers_of(proc.pid) == [], what=f"every helper of the sweep ended after {sig}")
    except BaseException:
        _kill_all(proc, helpers_of(proc.pid))
        raise
    expect = -signal.SIGKILL if sig == "SIGKILL" else 128 + getattr(signal, sig)
    assert proc.returncode == expect, (proc.returncode, errb.decode(errors="replace"), helpers)
    if sig != "SIGKILL":  # a deferred stop: a readable sweep file, marked incomplete (--resume goes on)
        import h5py

        with h5py.File(tmp_path / "k.h5", "r") as f:
            assert f.attrs["kind"] == "sweep" and not f.attrs["complete"]


# a sweep stand-in: forks a worker and dies at once; the worker starts (its initializer) only
# after that, as a worker does when the sweep is killed between its start and its initializer
_ORPHAN = """
import os, sys, time
sweep = os.getpid()
pid = os.fork()
if pid:
    print(pid, flush=True)
    os._exit(0)
while os.getppid() == sweep:  # the stand-in sweep is not gone yet
    time.sleep(0.01)
from auvsim.app.sweep.executors import _worker_init
_worker_init(sweep)
open(sys.argv[2], "w").write("survived")  # a worker would now wait for cases that never come
"""


def test_worker_started_after_its_sweep_died_exits(tmp_path, wait_until):
    survived = tmp_path / "survived"
    server = subprocess.run(
        [sys.executable, "-c", _ORPHAN, str(os.getpid()), str(survived)],
        env={**env(), LIFELINE: str(os.getpid())},
        capture_output=True,
        text=True,
    )
    assert server.returncode == 0, server.stderr
    worker = Path(f"/proc/{int(server.stdout)}")
    mark = f"{LIFELINE}={os.getpid()}".encode()

    def running() -> bool:  # an exited worker may stay a zombie if the new parent does not reap
        try:  # (and its pid, once reaped, may be another process's: the mark tells)
            return (worker / "stat").read_text().split(") ")[-1].split()[0] != "Z" and mark in (
                worker / "environ"
            ).read_bytes().split(b"\0")
        except OSError:
            return False

    # the worker held the stand-in's pipes: subprocess.run returned at their EOF, once the worker
    # had finished (exited, or written "survived"); what is left is its exit
    wait_until(lambda: not running(), what="the orphaned worker ended")
    assert not survived.exists(), "the worker went on after its sweep had died"


# a worker's start (its initializer) in a process that can start no other: prints whether it asked
# the kernel for SIGKILL at its parent's death (PR_GET_PDEATHSIG)
_NO_CHILD = """
import ctypes, os, subprocess
def refused(*a, **k):
    raise AssertionError("the worker's start ran a child process")
os.fork = os.posix_spawn = subprocess.Popen = refused
import ctypes.util
ctypes.util.find_library = refused
from auvsim.app.sweep.executors import _worker_init
_worker_init(os.getppid())
got = ctypes.c_int(0)
ctypes.CDLL(None).prctl(2, ctypes.byref(got), 0, 0, 0)
print("pdeathsig", got.value)
"""


def test_a_worker_starts_without_a_child_process():
    """The worker's initializer asks for ``SIGKILL`` at its sweep's death without starting a
    process. Before: ``ctypes.util.find_library("c")`` ran ``ldconfig -p`` in every starting worker;
    the suite stopped that child (SIGSTOP) before its exec, the worker waited in ``vfork`` for ever,
    and the child outlived the sweep holding its pipes (test_signal_with_stopped_workers_ends hung)."""
    res = subprocess.run(
        [sys.executable, "-c", _NO_CHILD], env=env(), capture_output=True, text=True, stdin=subprocess.DEVNULL
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split() == ["pdeathsig", str(int(signal.SIGKILL))], res.stdout


# a result longer than one atomic pipe write travels as a file of the pool's folder: a worker stopped
# or killed half-way through a long write left the pool's reader waiting for the rest for ever
# (before: 3 of 25 sweeps hung after Ctrl-C); a short one travels as it is, in one write
def test_long_results_travel_as_files_and_short_ones_in_one_pipe_write(tmp_path, monkeypatch):
    import pickle

    from auvsim.app.sweep import executors

    short = {"key": "c0", "summary": {"verdict": "converged"}, "trajectory": None, "error": "", "wall_time_s": 0.1}
    long = dict(short, key="c1", trajectory={"t": list(range(5000))})
    monkeypatch.setattr(executors, "run_case", lambda p: p["result"])
    got = executors.run_cases([{"result": short}], str(tmp_path))
    assert got == [short] and len(pickle.dumps(got)) <= executors.INLINE_BYTES <= select_pipe_buf() // 2
    got = executors.run_cases([{"result": short}, {"result": long}], str(tmp_path))
    assert isinstance(got, str) and Path(got).parent == tmp_path and len(got) < 200
    assert executors._load_results(got) == [short, long]
    assert list(tmp_path.iterdir()) == []  # read, then removed
    assert executors.run_cases([{"result": long}]) == [long]  # no folder: as it is


def select_pipe_buf() -> int:
    import select

    return getattr(select, "PIPE_BUF", 512)


def test_a_real_sweep_with_trajectories_is_whole(tmp_path, cmd):
    """Results through files (trajectories) and through the pipe (summaries) give the same cases."""
    import h5py

    sp = scenario(tmp_path, duration_s=4.0)
    ok(cmd("sweep", sp, "--offsets", "0:3:1", "--workers", "2", "-o", "full.h5", "-q"))
    ok(cmd("sweep", sp, "--offsets", "0:3:1", "--workers", "2", "-o", "summ.h5", "-q", "--summary-only"))
    with h5py.File(tmp_path / "full.h5", "r") as f, h5py.File(tmp_path / "summ.h5", "r") as g:
        a, b = f["cases"][:], g["cases"][:]
        assert len(f["cases_data"]) == 4
    assert sorted(a["closed_loop_cost"].tolist()) == sorted(b["closed_loop_cost"].tolist())


# -- 8. a resume never mixes inputs ------------------------------------------------------------------
def _interrupted_sweep(cmd, monkeypatch, tmp_path, sp) -> list:
    """A sweep (in-process) stopped by SIGTERM after its first finished case; returns the command's
    arguments. The signal is real, sent to this process once the sweep has recorded that case
    (``SweepFile.add``); the sweep defers it to its next safe point, as in a process."""
    import h5py

    from auvsim.app.sweep.store import SweepFile

    add, sent = SweepFile.add, []

    def add_then_sigterm(self, *a, **kw):
        add(self, *a, **kw)
        if not sent:
            sent.append(True)
            os.kill(os.getpid(), signal.SIGTERM)

    def not_deferred(signum, frame):  # this process's own handler: the sweep did not take the signal
        raise AssertionError("SIGTERM was not deferred by the sweep")

    args = ["sweep", sp, "--offsets", "0:10:1", "--workers", "1", "-o", "m.h5", "-q"]
    previous = signal.signal(signal.SIGTERM, not_deferred)
    try:
        with monkeypatch.context() as m:
            m.setattr(SweepFile, "add", add_then_sigterm)
            res = cmd(*args)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert sent and res.code == 128 + signal.SIGTERM, res
    assert any((tmp_path / "m.h5.journal").glob("c*.h5"))
    with h5py.File(tmp_path / "m.h5", "r") as f:
        assert not f.attrs["complete"] and 1 <= f["cases"].shape[0] < 11
    return args


@pytest.mark.parametrize("edit", ["vehicle", "seafloor profile"])
def test_resume_refuses_edited_inputs(tmp_path, cmd, monkeypatch, edit):
    import h5py

    (tmp_path / "veh.yaml").write_bytes(VEHICLE.read_bytes())
    (tmp_path / "p.csv").write_text("distance_m,height_m\n0,0\n100,1\n200,0\n3000,1\n")
    sp = scenario(tmp_path, vehicle="veh.yaml", seafloor={"model": "profile", "csv": "p.csv"})
    args = _interrupted_sweep(cmd, monkeypatch, tmp_path, sp)
    with h5py.File(tmp_path / "m.h5", "r") as f:  # the full text of each input is in the file
        stored = {d.attrs["name"]: d[()].decode() for d in f["inputs"].values()}
    assert stored == {"veh.yaml": VEHICLE.read_text(), "p.csv": (tmp_path / "p.csv").read_text()}
    name = {"vehicle": "veh.yaml", "seafloor profile": "p.csv"}[edit]
    before = (tmp_path / "m.h5").read_bytes()
    with open(tmp_path / name, "a") as fh:
        fh.write("\n" if edit == "vehicle" else "4000,0\n")
    err = exit2(cmd(*args, "--resume"), f"{edit} {name} was edited", "cannot --resume")
    assert "m.h5" in err
    assert (tmp_path / "m.h5").read_bytes() == before  # nothing touched
    # restored, the same resume completes the sweep
    with open(tmp_path / name, "rb+") as fh:
        data = fh.read()
        fh.seek(0)
        fh.truncate()
        fh.write(data[:-1] if edit == "vehicle" else data[: -len(b"4000,0\n")])
    ok(cmd(*args, "--resume"))


def test_resume_from_the_journal_alone_checks_inputs(tmp_path, cmd, monkeypatch):
    """After a full disk the output is removed and only the journal (with its manifest) is left."""
    (tmp_path / "veh.yaml").write_bytes(VEHICLE.read_bytes())
    sp = scenario(tmp_path, vehicle="veh.yaml")
    args = _interrupted_sweep(cmd, monkeypatch, tmp_path, sp)
    (tmp_path / "m.h5").unlink()
    (tmp_path / "veh.yaml").write_text(VEHICLE.read_text() + "\n")
    exit2(cmd(*args, "--resume"), "vehicle veh.yaml was edited", "manifest.json")
    assert any((tmp_path / "m.h5.journal").glob("c*.h5"))  # the journal is kept
