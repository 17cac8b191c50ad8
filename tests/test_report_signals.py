"""Every phase of ``auvsim report`` ends on a signal (issue 25, item 1): the start of the command,
the probe child reading a file, the report reading it, a figure being rendered, the files being
written, and after the report took its name. Real ``python -m auvsim``-like processes (the CLI's
own ``main``), real run and sweep files, real SIGINT, SIGTERM and SIGHUP, to the report alone or to
its process group (as a terminal's Ctrl-C is).

Before: the report never looked at the deferred signal, so it ran to the end and exited 0.

A phase is reached without a clock: a wrapper makes the report touch a file when it gets there
and hold there until the signal has come (``interrupt.requested()``, or the start-up's own
record of it), then go on, so that the report's own checks must end it. The test waits for the
process's end with a generous timeout (a hang fails rather than blocks the suite).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
import yaml
from small_scenario import SMALL

ROOT = Path(__file__).resolve().parents[1]
SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM, "SIGHUP": signal.SIGHUP}

_MAIN = """
from auvsim.app.cli import main
sys.argv = ["auvsim"] + sys.argv[1:]
main()
"""

_WAIT = """
def wait_for_the_signal():
    import time
    import auvsim.core.interrupt as interrupt
    while not interrupt.requested():
        time.sleep(0.01)
"""


def _held(module: str, name: str, phase: str, after: bool = False) -> str:
    """A wrapper script that replaces ``module.name`` by a function that touches ``at-PHASE`` and
    holds until the signal has come, before the real call (or ``after`` it)."""
    hold = f'    Path("at-{phase}").touch()\n    wait_for_the_signal()\n'
    body = f"    out = real(*a, **k)\n{hold}    return out\n" if after else f"{hold}    return real(*a, **k)\n"
    return (
        _WAIT
        + f"""
from pathlib import Path
import {module} as target
real = target.{name}
def held(*a, **k):
{body}target.{name} = held
"""
    )


HOLDS = {
    # the command has started (its signals deferred from here), nothing is parsed or read yet
    "start": """
import time
from pathlib import Path
import auvsim.app.cli as cli
real = cli.app
def held(*a, **k):
    Path("at-start").touch()
    while not cli._EARLY:
        time.sleep(0.01)
    return real(*a, **k)
cli.app = held
""",
    # the probe child (reading the first file in its own process) holds until it is ended
    "probe": """
import auvsim.results.probe as probe
probe._PROBE = ("from pathlib import Path\\nimport time\\nPath('at-probe').touch()\\n"
                "while True:\\n    time.sleep(0.01)\\n") + probe._PROBE
""",
    # the report reads the first file (after its probe)
    "read": _held("auvsim.app.report", "read_file", "read"),
    # the second figure is drawn and about to be rendered
    "render": _WAIT
    + """
from pathlib import Path
import auvsim.app.report.figures as figures
real = figures._png
calls = [0]
def held(*a, **k):
    calls[0] += 1
    if calls[0] == 2:
        Path("at-render").touch()
        wait_for_the_signal()
    return real(*a, **k)
figures._png = held
""",
    # --format md: every figure is written (into the temporary folder), report.md is being made
    "write": _held("auvsim.app.report", "render_md", "write"),
    # the report has its name; the command has not printed its tables yet
    "written": _held("auvsim.app.report", "write_report", "written", after=True),
}


def env() -> dict:
    e = {
        k: v
        for k, v in os.environ.items()
        if k not in ("AUVSIM_LIFELINE_PARENT", "PYTHONWARNINGS", "PYTHONDEVMODE", "PYTHONINSPECT")
    }
    e["PYTHONPATH"] = str(ROOT) + (os.pathsep + e["PYTHONPATH"] if e.get("PYTHONPATH") else "")
    return e


def auvsim(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "auvsim", *map(str, args)],
        cwd=cwd,
        env=env(),
        capture_output=True,
        stdin=subprocess.DEVNULL,
        timeout=300,
    )


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    """A folder with a real run file ``r.h5`` and a real sweep file ``w.h5`` (three offsets), made once."""
    d = tmp_path_factory.mktemp("report-inputs")
    (d / "s.yaml").write_text(yaml.safe_dump(SMALL, sort_keys=False), encoding="utf-8")
    for args in (
        ("run", "s.yaml", "-o", "r.h5", "-q"),
        ("sweep", "s.yaml", "--offsets", "0:2:1", "--workers", "1", "-o", "w.h5", "-q"),
    ):
        res = auvsim(*args, cwd=d)
        assert res.returncode == 0, res.stderr.decode(errors="replace")[-3000:]
    return d


@pytest.fixture
def here(tmp_path, inputs) -> Path:
    for name in ("r.h5", "w.h5"):
        os.link(inputs / name, tmp_path / name)  # the report only reads them
    return tmp_path


@pytest.fixture
def start():
    """``start(phase, *args, cwd)``: the report's command held at ``phase``, in its own process
    group; whatever a failed check leaves running is killed at the test's end."""
    procs: list[subprocess.Popen] = []

    def _start(phase: str, *args, cwd: Path) -> subprocess.Popen:
        code = "import sys\n" + HOLDS[phase] + _MAIN
        proc = subprocess.Popen(
            [sys.executable, "-c", code, *map(str, args)],
            cwd=cwd,
            env=env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        procs.append(proc)
        return proc

    yield _start
    for proc in procs:
        if proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()


def reach(proc: subprocess.Popen, marker: Path, wait_until) -> None:
    wait_until(marker.exists, proc, f"the report reached {marker.name}")


def send(proc: subprocess.Popen, sig: str, to_group: bool) -> None:
    (os.killpg if to_group else os.kill)(proc.pid, SIGNALS[sig])


def ended_by(proc: subprocess.Popen, sig: str) -> str:
    """Exit 128 + the signal, one line on stderr naming it, no traceback; returns that line."""
    try:
        out, errb = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the report did not end within 120 s of {sig}")
    err = errb.decode("utf-8", "replace")
    assert proc.returncode == 128 + SIGNALS[sig], (proc.returncode, err[-3000:], out.decode(errors="replace")[-2000:])
    assert "Traceback" not in err and "internal error" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("interrupted"), err
    if sig != "SIGINT":
        assert f"by {sig}" in lines[0], err
    return lines[0]


def nothing_written(folder: Path) -> None:
    """No report folder, no temporary folder or file of one: only the inputs and the markers."""
    left = sorted(p.name for p in folder.iterdir() if not p.name.startswith("at-"))
    assert left == ["r.h5", "w.h5"], left


CASES = [(sig, group) for sig in SIGNALS for group in (True, False) if (sig, group) != ("SIGHUP", False)]
IDS = [f"{sig}-{'group' if group else 'alone'}" for sig, group in CASES]
# the everyday suite: each phase once, each signal and each target (group, the report alone) at
# least once; the probe with the report alone (its child must be ended too); the rest is thorough
EVERYDAY = {("start", "SIGINT-group"), ("probe", "SIGTERM-alone"), ("read", "SIGHUP-group"), ("render", "SIGINT-alone")}
PHASE_CASES = [
    pytest.param(phase, sig, group, id=f"{i}-{phase}", marks=() if (phase, i) in EVERYDAY else pytest.mark.thorough)
    for phase in ("start", "probe", "read", "render")
    for (sig, group), i in zip(CASES, IDS)
]


@pytest.mark.parametrize("phase,sig,to_group", PHASE_CASES)
def test_signal_before_anything_is_written(here, start, wait_until, phase, sig, to_group):
    """At the start, in the probe of a file, reading it, rendering a figure: 128 + n, one line, and
    no report folder, no temporary. A signal to the report alone while its probe child holds ends
    the child too (before: the report waited for it, up to the probe's 600 s guard)."""
    proc = start(phase, "report", "r.h5", "w.h5", "-o", "rep", cwd=here)
    reach(proc, here / f"at-{phase}", wait_until)
    send(proc, sig, to_group)
    line = ended_by(proc, sig)
    assert "nothing was written under the report's name" in line
    nothing_written(here)


@pytest.mark.parametrize(
    "sig,to_group",
    [
        ("SIGINT", True),
        pytest.param("SIGTERM", False, marks=pytest.mark.thorough),
        pytest.param("SIGHUP", True, marks=pytest.mark.thorough),
    ],
    ids=["SIGINT-group", "SIGTERM-alone", "SIGHUP-group"],
)
def test_signal_while_the_files_are_written(here, start, wait_until, sig, to_group):
    """--format md, its figures already in the temporary folder, report.md being made: the
    temporary folder and what it held are removed, no report folder appears."""
    proc = start("write", "report", "r.h5", "w.h5", "-o", "rep", "--format", "md", cwd=here)
    reach(proc, here / "at-write", wait_until)
    staged = [p for p in here.iterdir() if p.name.startswith(".rep.tmp-")]
    assert len(staged) == 1 and len(list(staged[0].glob("*.png"))) >= 5, staged  # real files to remove
    send(proc, sig, to_group)
    ended_by(proc, sig)
    nothing_written(here)


def test_an_interrupted_report_leaves_the_old_one_alone(here, start, wait_until):
    """Into the folder of an earlier report: interrupted while writing, the earlier report's files
    are all there, unchanged, and nothing else."""
    done = auvsim("report", "r.h5", "w.h5", "-o", "rep", "--format", "md", cwd=here)
    assert done.returncode == 0, done.stderr.decode(errors="replace")
    before = {p.name: p.read_bytes() for p in (here / "rep").iterdir()}
    assert "report.md" in before and len(before) >= 6
    proc = start("write", "report", "r.h5", "w.h5", "-o", "rep", "--format", "md", cwd=here)
    reach(proc, here / "at-write", wait_until)
    send(proc, "SIGTERM", to_group=False)
    ended_by(proc, "SIGTERM")
    assert {p.name: p.read_bytes() for p in (here / "rep").iterdir()} == before
    assert sorted(p.name for p in here.iterdir() if not p.name.startswith("at-")) == ["r.h5", "rep", "w.h5"]


@pytest.mark.parametrize(
    "sig",
    [pytest.param("SIGINT", marks=pytest.mark.thorough), "SIGTERM", pytest.param("SIGHUP", marks=pytest.mark.thorough)],
)
def test_signal_once_the_report_has_its_name(here, start, wait_until, sig):
    """The report is whole when the signal comes: it stays, and the command still ends 128 + n,
    saying so (its tables are not printed)."""
    proc = start("written", "report", "r.h5", "w.h5", "-o", "rep", cwd=here)
    reach(proc, here / "at-written", wait_until)
    send(proc, sig, to_group=True)
    line = ended_by(proc, sig)
    assert "the report was complete before the signal came: rep/report.html" in line
    assert sorted(p.name for p in (here / "rep").iterdir()) == ["report.html"]
    assert (here / "rep" / "report.html").read_bytes().rstrip().endswith(b"</html>")
    assert not [p for p in here.iterdir() if ".tmp-" in p.name]


def test_uninterrupted_report_still_completes(here):
    """The same files without a signal: exit 0, the report in place, no temporary (the checks
    above cannot pass by a report that always fails)."""
    done = auvsim("report", "r.h5", "w.h5", "-o", "rep", cwd=here)
    assert done.returncode == 0, done.stderr.decode(errors="replace")
    assert sorted(p.name for p in (here / "rep").iterdir()) == ["report.html"]
    assert sorted(p.name for p in here.iterdir()) == ["r.h5", "rep", "w.h5"]
    with h5py.File(here / "w.h5", "r") as f:  # the inputs are untouched by a report
        assert f.attrs["kind"] == "sweep" and f.attrs["complete"]
