"""Every phase of a sweep ends on a signal (issue 25, item 1): the checks before any case, the
worker pool's start, the cases, a refine round, the final write; with workers stopped
(SIGSTOP) too. Real ``auvsim sweep`` processes and real signals, to the sweep alone or to its
process group (as a terminal's Ctrl-C is).

A phase is reached without a clock: a wrapper script makes the sweep touch a file when it gets
there and, where the phase would otherwise be over before the test could signal it, hold there
until the signal has come (``interrupt.requested()``) or the test lets it go on (a ``go`` file).
The tests then wait for the process's end however slow the machine (pytest-timeout ends a hang).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
from test_robustness import _kill_all, env, helpers_of, scenario

SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM, "SIGHUP": signal.SIGHUP}

_MAIN = """
from auvsim.app.cli import main
sys.argv = ["auvsim"] + sys.argv[1:]
main()
"""

# each worker holds in its preload list, after auvsim's own modules (the pool is starting: no
# worker has taken a case yet) until the test touches ``go``
PRELOAD_HOLD = """
import os, time
from pathlib import Path
Path("preloading").touch()
while not Path("go").exists():
    time.sleep(0.01)
"""
HOLD_POOL_START = (
    """
import sys, os
sys.path.insert(0, os.getcwd())
import auvsim.app.sweep.executors as ex
ex.WORKER_PRELOAD.append("phase_preload_hold")
"""
    + _MAIN
)

# the sweep holds in its checks of the cases (before anything is written) until the signal comes
HOLD_CHECKS = (
    """
import sys, time
from pathlib import Path
import auvsim.core.interrupt as interrupt
import auvsim.app.sweep.driver as d
real = d.validate_cases
def held(*a, **k):
    Path("checking").touch()
    while not interrupt.requested():
        time.sleep(0.01)
    return real(*a, **k)
d.validate_cases = held
"""
    + _MAIN
)

# the executor's second round is the first refine round: the sweep holds as it begins, until the
# signal comes (the pool's workers are alive and idle)
HOLD_REFINE = (
    """
import sys, time
from pathlib import Path
import auvsim.core.interrupt as interrupt
from auvsim.app.sweep.executors import LocalExecutor
real = LocalExecutor.run
rounds = [0]
def run(self, *a, **k):
    rounds[0] += 1
    if rounds[0] == 2:
        Path("refining").touch()
        while not interrupt.requested():
            time.sleep(0.01)
    return real(self, *a, **k)
LocalExecutor.run = run
"""
    + _MAIN
)

# the sweep holds as it closes its complete output, until the signal comes
HOLD_CLOSE = (
    """
import sys, time
from pathlib import Path
import auvsim.core.interrupt as interrupt
from auvsim.app.sweep.store import SweepFile
real = SweepFile.close
def close(self, complete):
    if complete:
        Path("closing").touch()
        while not interrupt.requested():
            time.sleep(0.01)
    return real(self, complete)
SweepFile.close = close
"""
    + _MAIN
)


def _start(code: str, *args, cwd: Path) -> subprocess.Popen:
    """A wrapped ``auvsim`` (``code`` then the CLI) in its own process group."""
    return subprocess.Popen(
        [sys.executable, "-c", "import sys\n" + code, *map(str, args)],
        cwd=cwd,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
    )


def _send(proc: subprocess.Popen, sig: int, to_group: bool) -> None:
    if to_group:
        os.killpg(proc.pid, sig)
    else:
        os.kill(proc.pid, sig)


def _ended_by(proc: subprocess.Popen, sig: int, wait_until) -> str:
    """The process ends with 128 + ``sig`` and one line naming the signal, no traceback, and no
    helper process of it is left; returns its stderr."""
    try:
        _, errb = proc.communicate()  # EOF on both pipes: nobody holds them any more
        wait_until(lambda: helpers_of(proc.pid) == [], what="every helper of the sweep ended")
    except BaseException:
        _kill_all(proc, helpers_of(proc.pid))
        raise
    err = errb.decode("utf-8", "replace")
    assert proc.returncode == 128 + sig, (proc.returncode, err[-3000:])
    assert "Traceback" not in err and "EOFError" not in err and "internal error" not in err, err[-3000:]
    assert "interrupted" in err, err[-3000:]
    if sig != signal.SIGINT:
        assert signal.Signals(sig).name in err, err
    return err


def _wait_file(proc, path: Path, wait_until, what: str) -> None:
    try:
        wait_until(path.exists, proc, what)
    except BaseException:
        _kill_all(proc, helpers_of(proc.pid))
        raise


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:  # it has ended
        return b""


def _table(path: Path) -> list:
    with h5py.File(path, "r") as f:
        assert f.attrs["complete"]
        t = f["cases"][:]
    return sorted(zip(t["key"].tolist(), t["verdict"].tolist(), t["closed_loop_cost"].tolist()))


SWEEP = ("sweep", "s.yaml", "--offsets", "0:6:2", "--workers", "2", "-o", "o.h5", "-q")


@pytest.mark.parametrize(
    "sig,to_group",
    [
        pytest.param("SIGINT", True, id="SIGINT-group"),
        pytest.param("SIGTERM", True, id="SIGTERM-group", marks=pytest.mark.thorough),
        pytest.param("SIGHUP", True, id="SIGHUP-group"),
        pytest.param("SIGINT", False, id="SIGINT", marks=pytest.mark.thorough),
        pytest.param("SIGTERM", False, id="SIGTERM", marks=pytest.mark.thorough),
    ],
)
def test_signal_while_the_pool_starts(tmp_path, wait_until, sig, to_group):
    """The workers are importing their preload list (no case has begun): the sweep ends with
    128 + n and the resume hint. Before (a forkserver): Ctrl-C to the group ended the forkserver
    with a traceback and the sweep with exit 1 ``internal error: EOFError: unexpected EOF``."""
    scenario(tmp_path, duration_s=4.0)
    (tmp_path / "phase_preload_hold.py").write_text(PRELOAD_HOLD, encoding="utf-8")
    proc = _start(HOLD_POOL_START, *SWEEP, cwd=tmp_path)
    _wait_file(proc, tmp_path / "preloading", wait_until, "a worker began its preload list")
    # the pool starts while the sweep checks its cases: the sweep waits for it once its output is open
    _wait_file(proc, tmp_path / "o.h5.journal" / "writing", wait_until, "the sweep opened its output")
    _send(proc, SIGNALS[sig], to_group)
    (tmp_path / "go").touch()
    err = _ended_by(proc, SIGNALS[sig], wait_until)
    assert "--resume" in err
    with h5py.File(tmp_path / "o.h5", "r") as f:  # a readable sweep file, no case in it, marked incomplete
        assert f.attrs["kind"] == "sweep" and not f.attrs["complete"] and f["cases"].shape == (0,)


@pytest.mark.parametrize(
    "sig",
    ["SIGINT", pytest.param("SIGTERM", marks=pytest.mark.thorough), pytest.param("SIGHUP", marks=pytest.mark.thorough)],
)
def test_signal_while_the_cases_are_checked_writes_nothing(tmp_path, wait_until, sig):
    """Before the first case, while the sweep checks its cases: 128 + n, and nothing on disk."""
    scenario(tmp_path, duration_s=4.0)
    proc = _start(HOLD_CHECKS, *SWEEP, cwd=tmp_path)
    _wait_file(proc, tmp_path / "checking", wait_until, "the sweep began checking its cases")
    _send(proc, SIGNALS[sig], to_group=True)
    _ended_by(proc, SIGNALS[sig], wait_until)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checking", "s.yaml"]


@pytest.mark.parametrize(
    "sig,stop",
    [
        ("SIGTERM", "one-worker"),
        pytest.param("SIGINT", "all-workers", marks=pytest.mark.thorough),
        ("SIGTERM", "trackers-and-workers"),
        pytest.param("SIGINT", "one-worker", marks=pytest.mark.thorough),
        pytest.param("SIGTERM", "all-workers", marks=pytest.mark.thorough),
        pytest.param("SIGINT", "trackers-and-workers", marks=pytest.mark.thorough),
    ],
)
def test_signal_with_stopped_workers_ends(tmp_path, wait_until, sig, stop):
    """Workers (or the resource trackers too) stopped by SIGSTOP, then
    the signal to the sweep: it still ends with 128 + n and no process of it is left. Before: the
    sweep printed "interrupted by SIGTERM" and waited for ever for its stopped worker."""
    scenario(tmp_path, duration_s=4000.0)  # long cases: they are running when the workers stop
    proc = _start(_MAIN, "sweep", "s.yaml", "--offsets", "0:10:1", "--workers", "2", "-o", "o.h5", "-q", cwd=tmp_path)

    def workers() -> list[int]:  # the pool's workers (loky's worker module)
        return [pid for pid in helpers_of(proc.pid) if b"popen_loky" in _cmdline(pid)]

    def started() -> bool:
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended (exit code {proc.returncode}) before its workers started")
        return len(workers()) >= 2 and (tmp_path / "o.h5.journal" / "writing").exists()

    try:  # the pool starts while the sweep checks its cases: the cases run once the output is open
        wait_until(started, what="two workers started and the output open")
        targets = {"one-worker": workers()[:1], "all-workers": workers(), "trackers-and-workers": helpers_of(proc.pid)}[
            stop
        ]
        for pid in targets:
            os.kill(pid, signal.SIGSTOP)
    except BaseException:
        _kill_all(proc, helpers_of(proc.pid))
        raise
    os.kill(proc.pid, SIGNALS[sig])
    _ended_by(proc, SIGNALS[sig], wait_until)
    with h5py.File(tmp_path / "o.h5", "r") as f:
        assert f.attrs["kind"] == "sweep" and not f.attrs["complete"]


@pytest.mark.parametrize(
    "sig,to_group",
    [
        pytest.param("SIGINT", True, id="SIGINT-group"),
        pytest.param("SIGTERM", False, id="SIGTERM", marks=pytest.mark.thorough),
    ],
)
def test_signal_in_a_refine_round_then_resume(tmp_path, wait_until, cli, sig, to_group):
    """As the first refine round begins (the grid is done, the pool's workers idle): 128 + n, the
    grid's cases kept; ``--resume`` then completes the sweep with exactly the cases of an
    uninterrupted one (the resume and the uninterrupted sweep in this process)."""
    sp = scenario(
        tmp_path, duration_s=40.0, controller={"model": "lti", "horizon_steps": 10, "weights": {"mode": "constant"}}
    )
    args = ("sweep", sp.name, "--offsets", "-40:200:20", "--refine", "--workers", "2", "-q", "--summary-only")
    proc = _start(HOLD_REFINE, *args, "-o", "o.h5", cwd=tmp_path)
    _wait_file(proc, tmp_path / "refining", wait_until, "the first refine round began")
    _send(proc, SIGNALS[sig], to_group)
    assert "--resume" in _ended_by(proc, SIGNALS[sig], wait_until)
    with h5py.File(tmp_path / "o.h5", "r") as f:
        refined = f["cases"]["refined"][:]
        assert not f.attrs["complete"] and refined.size == 13 and not refined.any()
    here = ("sweep", sp, *args[2:])
    for extra in (("-o", tmp_path / "o.h5", "--resume"), ("-o", tmp_path / "ref.h5")):
        res = cli(*here, *extra)
        assert res.exit_code == 0, res.stderr[-3000:]
    resumed, reference = _table(tmp_path / "o.h5"), _table(tmp_path / "ref.h5")
    assert resumed == reference and len(reference) > 13  # the refine rounds ran after the resume


@pytest.mark.parametrize("sig", [pytest.param("SIGINT", marks=pytest.mark.thorough), "SIGTERM"])
def test_signal_while_the_output_is_closed(tmp_path, wait_until, sig):
    """As the complete output is being closed: the close finishes (nothing half-written: the file
    is complete, its journal gone) and the command ends with 128 + n, not with its tables."""
    scenario(tmp_path, duration_s=4.0)
    proc = _start(HOLD_CLOSE, *SWEEP, cwd=tmp_path)
    _wait_file(proc, tmp_path / "closing", wait_until, "the sweep began closing its output")
    _send(proc, SIGNALS[sig], to_group=True)
    _ended_by(proc, SIGNALS[sig], wait_until)
    assert len(_table(tmp_path / "o.h5")) == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["closing", "o.h5", "s.yaml"]


# the sweep holds after its first result until the test touches ``go``
HOLD_FIRST_RESULT = (
    """
import sys, time
from pathlib import Path
from auvsim.app.sweep.executors import LocalExecutor
real = LocalExecutor.run
def run(self, payloads, on_result):
    def first(result, seen=[0]):
        on_result(result)
        seen[0] += 1
        if seen[0] == 1:
            Path("first-result").touch()
            while not Path("go").exists():
                time.sleep(0.01)
    return real(self, payloads, first)
LocalExecutor.run = run
"""
    + _MAIN
)


@pytest.mark.parametrize("sig", ["SIGHUP", pytest.param("SIGINT", marks=pytest.mark.thorough)])
def test_a_signal_ignored_at_start_stays_ignored(tmp_path, wait_until, sig):
    """A sweep started with the signal ignored, as ``nohup`` starts it (SIGHUP) or a shell its
    background job (SIGINT), keeps ignoring it: the terminal's hang-up does not stop it. Before,
    auvsim's deferral replaced the inherited SIG_IGN, and the sweep ended with 129."""
    scenario(tmp_path, duration_s=4.0)

    def ignore():
        signal.signal(SIGNALS[sig], signal.SIG_IGN)

    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys\n" + HOLD_FIRST_RESULT, *SWEEP],
        cwd=tmp_path,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
        preexec_fn=ignore,
    )
    _wait_file(proc, tmp_path / "first-result", wait_until, "the first case finished")
    os.killpg(proc.pid, SIGNALS[sig])
    (tmp_path / "go").touch()
    _, errb = proc.communicate()
    assert proc.returncode == 0, errb.decode(errors="replace")[-3000:]
    assert len(_table(tmp_path / "o.h5")) == 4


# ``auvsim run`` holds once its results file is in place (its last safe point is behind it) until
# the signal comes
HOLD_AFTER_WRITE = (
    """
import sys, time
from pathlib import Path
import auvsim.core.interrupt as interrupt
import auvsim.results.runfile as runfile
real = runfile.write_run_file
def write(*a, **k):
    out = real(*a, **k)
    Path("written").touch()
    while not interrupt.requested():
        time.sleep(0.01)
    return out
runfile.write_run_file = write
"""
    + _MAIN
)


def test_signal_after_a_run_wrote_its_file(tmp_path, wait_until):
    """A signal once ``auvsim run`` has its file in place: the file stays whole and the command
    ends with 128 + n, saying its work had completed (before: exit 0, as if no signal had come)."""
    scenario(tmp_path, duration_s=4.0)
    proc = _start(HOLD_AFTER_WRITE, "run", "s.yaml", "-o", "r.h5", "-q", cwd=tmp_path)
    _wait_file(proc, tmp_path / "written", wait_until, "the run wrote its file")
    os.kill(proc.pid, signal.SIGTERM)
    _, errb = proc.communicate()
    err = errb.decode("utf-8", "replace")
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "interrupted by SIGTERM: the command had completed" in err and "Traceback" not in err, err
    with h5py.File(tmp_path / "r.h5", "r") as f:
        assert f.attrs["kind"] == "run"


# the case at offset 20 m ends its worker process (as a crash in a native library would), every time
CRASH_CASE = """
import os
import auvsim.app.sweep.executors as ex

_real = ex.run_case


def run_case(payload):
    if payload["data"]["initial"]["offset_m"] == 20.0:
        os._exit(7)
    return _real(payload)


ex.run_case = run_case
"""
WITH_CRASH_CASE = (
    """
import sys, os
sys.path.insert(0, os.getcwd())
import auvsim.app.sweep.executors as ex
ex.WORKER_PRELOAD.append("crash_case")
"""
    + _MAIN
)


# one worker (every chunk on the one pool process) is a further variant: the thorough profile
@pytest.mark.parametrize("workers", [pytest.param(1, marks=pytest.mark.thorough), 2])
def test_a_case_that_kills_its_worker_is_an_error_row_and_the_others_run(tmp_path, workers):
    """A case whose worker process dies (``os._exit`` in the worker, real processes): the cases in
    flight with it (by then in chunks of several short cases) become suspects and run again one at
    a time on a new pool; the one that kills its worker again is recorded as an error case, every
    other case as usual, and the sweep completes (exit 0)."""
    scenario(tmp_path, duration_s=4.0)
    (tmp_path / "crash_case.py").write_text(CRASH_CASE, encoding="utf-8")
    proc = _start(
        WITH_CRASH_CASE,
        "sweep",
        "s.yaml",
        "--offsets",
        "0:39:1",
        "--workers",
        workers,
        "-o",
        "o.h5",
        "-q",
        cwd=tmp_path,
    )
    out, err = proc.communicate()
    assert proc.returncode == 0, err.decode(errors="replace")[-3000:]
    with h5py.File(tmp_path / "o.h5", "r") as f:
        assert f.attrs["complete"]
        t = f["cases"][:]
    rows = {float(r["initial.offset_m"]): (r["verdict"].decode(), r["error"].decode()) for r in t}
    assert sorted(rows) == [float(x) for x in range(40)]
    assert rows.pop(20.0) == ("error", "the worker process died while running this case (exit code {EXIT(7)})")
    assert all(v != "error" and not e for v, e in rows.values()), rows


# the case at 0 m ends its worker once the case at 1 m has begun in the other worker; the case at
# 1 m holds for ever the first time (until its worker is ended) and runs as usual the second
BUSY_BESIDE_CRASH = """
import os, time
from pathlib import Path
import auvsim.app.sweep.executors as ex

_real = ex.run_case


def run_case(payload):
    offset = payload["data"]["initial"]["offset_m"]
    if offset == 0.0:
        while not Path("holding").exists():
            time.sleep(0.01)
        os._exit(7)
    if offset == 1.0 and not Path("holding").exists():
        Path("holding").touch()
        while True:
            time.sleep(0.05)
    return _real(payload)


ex.run_case = run_case
"""


def test_a_worker_busy_when_another_dies_is_ended_too(tmp_path):
    """One worker dies while the other is inside a case that would not end: the sweep ends the
    busy worker (``SIGKILL``), runs both cases again one at a time, records the one that kills
    its worker as an error and the other as usual. Before: the broken pool's own shutdown sent
    ``SIGTERM``, which the workers keep blocked, and waited for the busy worker for ever (seen in
    the suite: a worker blocked writing its result)."""
    scenario(tmp_path, duration_s=4.0)
    (tmp_path / "crash_case.py").write_text(BUSY_BESIDE_CRASH, encoding="utf-8")
    proc = _start(
        WITH_CRASH_CASE, "sweep", "s.yaml", "--offsets", "0:1:1", "--workers", 2, "-o", "o.h5", "-q", cwd=tmp_path
    )
    out, err = proc.communicate()
    assert proc.returncode == 0, err.decode(errors="replace")[-3000:]
    with h5py.File(tmp_path / "o.h5", "r") as f:
        t = f["cases"][:]
    rows = {float(r["initial.offset_m"]): (r["verdict"].decode(), r["error"].decode()) for r in t}
    assert rows[0.0] == ("error", "the worker process died while running this case (exit code {EXIT(7)})")
    assert rows[1.0][0] != "error" and not rows[1.0][1], rows


# a fresh process starts a pool and waits for its worker; prints the signals blocked or ignored
# (``SigBlk``, ``SigIgn`` of /proc/<pid>/status) of every helper (workers and resource trackers), and
# those blocked in itself, before and after
HELPER_MASKS = """
import json, os
from auvsim.app.sweep.executors import LocalExecutor, helpers
def mask(pid, which=("SigBlk:",)):
    out = 0
    for line in open(f"/proc/{pid}/status"):
        if line.startswith(which):
            out |= int(line.split()[1], 16)
    return out
def shielded(pid):  # blocked or ignored
    return mask(pid, ("SigBlk:", "SigIgn:"))
before = mask(os.getpid())
ex = LocalExecutor(1)
ex.prepare()
ex.run([], print)
ex._pool.submit(os.getpid).result()  # the worker has started
print(json.dumps({"helpers": {" ".join(p.cmdline())[:80]: shielded(p.pid) for p in helpers()},
                  "before": before, "after": mask(os.getpid())}))
ex.close()
"""


def test_the_helpers_start_with_the_group_signals_blocked(tmp_path):
    """The workers start with SIGINT, SIGTERM and SIGHUP blocked (and keep them so), the resource
    trackers too (each then ignores SIGINT and SIGTERM itself), and the sweep's own mask is as it
    was. Before: multiprocessing unblocks SIGINT and SIGTERM in the parent
    right after it spawns the resource tracker, so the forkserver, spawned next, started with them
    open, and a Ctrl-C to the group while it imported ended it with a ``KeyboardInterrupt``
    traceback (CI, stop 30)."""
    import json

    out = subprocess.run(
        [sys.executable, "-c", HELPER_MASKS],
        cwd=tmp_path,
        env=env(),
        capture_output=True,
        text=True,
        check=True,
        stdin=subprocess.DEVNULL,
    ).stdout
    masks = json.loads(out.splitlines()[-1])
    group = sum(1 << (int(s) - 1) for s in SIGNALS.values())
    assert any("popen_loky" in cmd for cmd in masks["helpers"]), masks  # the worker
    assert any("resource_tracker" in cmd for cmd in masks["helpers"]), masks
    for cmd, m in masks["helpers"].items():
        assert m & group == group, (cmd, masks)
    assert masks["after"] == masks["before"], masks
