"""Issue 34, item 2: every stop of every helper process of a sweep, at every phase, ends cleanly.

Real ``auvsim sweep`` processes in their own process group (as a shell or a batch system starts
them) and real signals:

* every process of the group but the sweep given ``SIGSTOP`` at 0.5, 1, 2, 4 and 8 s after the
  start (the pool starting, the cases running), and once both workers are in their start (reached
  by progress: a busy machine moves the times' phases), then ``SIGTERM`` to the sweep: it exits with 143,
  nothing of its process group is left (no stopped, orphaned or zombie process, the resource
  tracker included) and its output holds every case whose result it had received;
* ``SIGKILL`` to the worker running a case: the case runs again once; killed again, it is
  recorded as failed with the reason, and the other cases run as usual;
* ``SIGKILL`` to the sweep: its helpers end, and ``--resume`` completes the sweep with no case
  lost and none of the finished ones run again.

The stop times are what the issue names: when the stop comes, not a deadline (a busy machine
only moves the phase a time falls in). The sweep's cases are made slow and countable by a wrapper
(each case sleeps 0.3 s in its worker and logs its start and end), so that cases finish and run
at every time however fast the machine. Apart from the issue's own bound on the exit (10 s, given
here 60 s for a busy machine), nothing waits on a clock: the tests poll for progress and
pytest-timeout ends a hang. 0.5 s and 4 s run in the everyday suite, the other times in the
thorough profile (``python -m pytest -m thorough tests/test_stops.py``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest
from test_robustness import env, scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import contextlib

from stop_phases import group_of as group  # noqa: E402  (the benchmark's reader of a process group, /proc)

_MAIN = """
from auvsim.app.cli import main
sys.argv = ["auvsim"] + sys.argv[1:]
main()
"""

# in the workers: every case logs its start and end (pid, key) to ran.log and sleeps 0.3 s; the
# case at offset 3 m, while a file "hold" exists, logs "holding" and waits until its worker ends
WORKER_LOG = """
import os, time
from pathlib import Path
import auvsim.app.sweep.executors as ex

_real = ex.run_case
LOG = Path(os.environ["AUVSIM_TEST_DIR"]) / "ran.log"


def _log(*words):
    fd = os.open(LOG, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, (" ".join(map(str, words)) + "\\n").encode())
    finally:
        os.close(fd)


def run_case(payload):
    _log("start", os.getpid(), payload["key"])
    if payload["data"]["initial"]["offset_m"] == 3.0 and (LOG.parent / "hold").exists():
        _log("holding", os.getpid(), payload["key"])
        while True:
            time.sleep(0.05)
    time.sleep(0.3)
    out = _real(payload)
    _log("end", os.getpid(), payload["key"])
    return out


ex.run_case = run_case
"""

# in the sweep: the key of every result it has handled (journaled) goes to delivered.log
WITH_LOGS = (
    """
import sys, os
sys.path.insert(0, os.environ["AUVSIM_TEST_DIR"])
import auvsim.app.sweep.executors as ex
ex.WORKER_PRELOAD.append("stop_worker_log")
if os.environ.get("AUVSIM_TEST_HOLD_START"):  # each worker holds in its start (after its imports)
    ex.WORKER_PRELOAD.insert(len(ex.WORKER_PRELOAD) - 2, "stop_preload_hold")
real = ex.LocalExecutor.run
def run(self, payloads, on_result):
    def logged(result):
        on_result(result)
        with open(os.path.join(os.environ["AUVSIM_TEST_DIR"], "delivered.log"), "a") as fh:
            fh.write(result["key"] + "\\n")
    return real(self, payloads, logged)
ex.LocalExecutor.run = run
"""
    + _MAIN
)


# in a worker's start, before the warm-up: says so (a file per worker) and holds until the worker ends
PRELOAD_HOLD = """
import os, time
from pathlib import Path
Path(os.environ["AUVSIM_TEST_DIR"], f"starting-{os.getpid()}").touch()
while True:
    time.sleep(0.05)
"""


def _start(tmp_path: Path, *args, hold_start: bool = False) -> subprocess.Popen:
    (tmp_path / "stop_worker_log.py").write_text(WORKER_LOG, encoding="utf-8")
    (tmp_path / "stop_preload_hold.py").write_text(PRELOAD_HOLD, encoding="utf-8")
    e = env()
    e["AUVSIM_TEST_DIR"] = str(tmp_path)
    if hold_start:
        e["AUVSIM_TEST_HOLD_START"] = "1"
    err = open(tmp_path / "sweep.err", "wb")  # a file, not a pipe: a helper left behind holds no pipe of ours  # noqa: SIM115 (the child's stderr: closed when the child is reaped)
    try:
        return subprocess.Popen(
            [sys.executable, "-c", "import sys\n" + WITH_LOGS, "sweep", "s.yaml", *map(str, args)],
            cwd=tmp_path,
            env=e,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err,
            start_new_session=True,
        )
    finally:
        err.close()


def _kill_group(pgid: int) -> None:
    for pid, _s, _c in group(pgid):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def _group_gone(proc: subprocess.Popen) -> None:
    """Nothing of the sweep's process group is left: no stopped, running, orphaned or zombie
    process (the sweep itself is reaped by ``proc.wait``)."""
    left = []

    def gone():
        left[:] = group(proc.pid)
        return not left

    deadline = time.monotonic() + 60.0  # an orphan's zombie is reaped by init meanwhile
    while not gone():
        if time.monotonic() > deadline:
            _kill_group(proc.pid)
            pytest.fail(f"left of the sweep's process group 60 s after its end: {left}")
        time.sleep(0.05)


def _lines(path: Path) -> list[list[str]]:
    return [ln.split() for ln in path.read_text().splitlines()] if path.exists() else []


def _stored_keys(out: Path) -> list[str]:
    if not out.exists():
        return []
    with h5py.File(out, "r") as f:
        return [k.decode() for k in f["cases"]["key"][:] if k]


def _err(tmp_path: Path) -> str:
    return (tmp_path / "sweep.err").read_text(errors="replace")


@pytest.mark.parametrize(
    "at",
    [
        0.5,
        pytest.param(1.0, marks=pytest.mark.thorough),
        pytest.param(2.0, marks=pytest.mark.thorough),
        4.0,
        pytest.param(8.0, marks=pytest.mark.thorough),
    ],
)
def test_helpers_stopped_then_sigterm_ends_cleanly(tmp_path, at):
    scenario(tmp_path, duration_s=4.0)
    proc = _start(tmp_path, "--offsets", "0:199:1", "--workers", "2", "-o", "o.h5", "-q")
    try:
        time.sleep(at)  # the stop time: when the stop comes, not a deadline
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended (exit {proc.returncode}) before {at} s: {_err(tmp_path)[-2000:]}")
        stopped = [pid for pid, _s, _c in group(proc.pid) if pid != proc.pid]
        for pid in stopped:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGSTOP)
        os.kill(proc.pid, signal.SIGTERM)
        try:
            rc = proc.wait(60.0)  # the 10 s, with room for a busy machine
        except subprocess.TimeoutExpired:
            pytest.fail(
                f"the sweep was still alive 60 s after SIGTERM ({len(stopped)} helpers stopped at {at} s); "
                f"its group: {group(proc.pid)}"
            )
        _group_gone(proc)
    finally:
        _kill_group(proc.pid)
        proc.wait()
    err = _err(tmp_path)
    if rc == -signal.SIGTERM:  # before the interpreter reached auvsim's handler (a shell's $? is 143 too):
        assert not stopped and not (tmp_path / "o.h5").exists()  # no helper started, nothing written
        return
    assert rc == 143, (rc, err[-3000:])
    assert "Traceback" not in err and "interrupted" in err and "SIGTERM" in err, err[-3000:]
    delivered = {k for (k,) in _lines(tmp_path / "delivered.log")}
    stored = _stored_keys(tmp_path / "o.h5")
    assert len(stored) == len(set(stored)), "a case is stored twice"
    assert delivered <= set(stored), sorted(delivered - set(stored))  # every finished case is kept


def test_helpers_stopped_while_the_pool_starts_then_sigterm_ends_cleanly(tmp_path):
    """The pool's start reached by progress, not by a clock: both workers are in their start
    (their initializer, after the imports) and the output is open; every helper is stopped, then
    SIGTERM to the sweep: 143, nothing of its group left, no case in the output."""
    scenario(tmp_path, duration_s=4.0)
    proc = _start(tmp_path, "--offsets", "0:19:1", "--workers", "2", "-o", "o.h5", "-q", hold_start=True)
    try:
        _wait(
            lambda: len(list(tmp_path.glob("starting-*"))) >= 2 and (tmp_path / "o.h5.journal" / "writing").exists(),
            proc,
            "both workers were starting and the output was open",
            tmp_path,
        )
        stopped = [pid for pid, _s, _c in group(proc.pid) if pid != proc.pid]
        for pid in stopped:
            os.kill(pid, signal.SIGSTOP)
        os.kill(proc.pid, signal.SIGTERM)
        rc = proc.wait(60.0)  # the 10 s, with room for a busy machine
        _group_gone(proc)
    finally:
        _kill_group(proc.pid)
        proc.wait()
    err = _err(tmp_path)
    assert len(stopped) >= 3, stopped  # the two workers and the resource tracker at least
    assert rc == 143 and "Traceback" not in err and "SIGTERM" in err, (rc, err[-3000:])
    assert _stored_keys(tmp_path / "o.h5") == []


def _wait(pred, proc: subprocess.Popen, what: str, tmp_path: Path) -> None:
    while not pred():
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended (exit {proc.returncode}) before {what}: {_err(tmp_path)[-3000:]}")
        time.sleep(0.02)


def _holding(tmp_path: Path, n: int) -> list[int]:
    return [int(w[1]) for w in _lines(tmp_path / "ran.log") if w[0] == "holding"][n - 1 : n]


@pytest.mark.parametrize("kills", [1, 2])
def test_a_worker_killed_mid_case(tmp_path, kills):
    """SIGKILL to the worker inside the case at 3 m: the case runs again (alone, on a new pool);
    if that worker is killed too, the case is recorded as failed with the reason, once; every
    other case is recorded as usual and the sweep completes (exit 0)."""
    scenario(tmp_path, duration_s=4.0)
    (tmp_path / "hold").touch()
    proc = _start(tmp_path, "--offsets", "0:7:1", "--workers", "2", "-o", "o.h5", "-q")
    try:
        for n in range(1, kills + 1):
            _wait(lambda: _holding(tmp_path, n), proc, f"the case at 3 m began (try {n})", tmp_path)  # noqa: B023 (called within this iteration)
            if n == kills:
                (tmp_path / "hold").unlink()
            os.kill(_holding(tmp_path, n)[0], signal.SIGKILL)
        rc = proc.wait()
        _group_gone(proc)
    finally:
        _kill_group(proc.pid)
        proc.wait()
    err = _err(tmp_path)
    assert rc == 0, err[-3000:]
    with h5py.File(tmp_path / "o.h5", "r") as f:
        assert f.attrs["complete"]
        rows = {float(r["initial.offset_m"]): (r["verdict"].decode(), r["error"].decode()) for r in f["cases"][:]}
    assert sorted(rows) == [float(x) for x in range(8)]
    starts = [w[2] for w in _lines(tmp_path / "ran.log") if w[0] == "start"]
    key3 = [w[2] for w in _lines(tmp_path / "ran.log") if w[0] == "holding"][0]
    assert starts.count(key3) == 2  # run once, then retried once
    verdict, error = rows.pop(3.0)
    if kills == 1:  # the retry ran as usual
        assert verdict != "error" and not error, (verdict, error)
    else:
        assert verdict == "error" and "worker process died while running this case" in error, error
        assert "SIGKILL" in error, error  # the reason: how the worker ended
    bad = {k: r for k, r in rows.items() if r[0] == "error" or r[1]}
    assert not bad, (bad, _lines(tmp_path / "ran.log"))


def test_the_sweep_killed_then_resume_loses_and_repeats_nothing(tmp_path):
    """SIGKILL to the sweep once some cases are journaled: its helpers end with it; ``--resume``
    completes the sweep, every case stored once, and no case whose result the killed sweep had
    received runs again."""
    scenario(tmp_path, duration_s=4.0)
    args = ("--offsets", "0:15:1", "--workers", "2", "-o", "o.h5", "-q")
    proc = _start(tmp_path, *args)
    try:
        _wait(lambda: len(_lines(tmp_path / "delivered.log")) >= 4, proc, "4 cases were journaled", tmp_path)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait() == -signal.SIGKILL
        _group_gone(proc)
    finally:
        _kill_group(proc.pid)
        proc.wait()
    before = {k for (k,) in _lines(tmp_path / "delivered.log")}
    ran_before = len(_lines(tmp_path / "ran.log"))
    proc = _start(tmp_path, *args, "--resume")
    try:
        rc = proc.wait()
        _group_gone(proc)
    finally:
        _kill_group(proc.pid)
        proc.wait()
    assert rc == 0, _err(tmp_path)[-3000:]
    with h5py.File(tmp_path / "o.h5", "r") as f:
        assert f.attrs["complete"]
        t = f["cases"][:]
    keys = [k.decode() for k in t["key"]]
    assert len(keys) == len(set(keys)) == 16  # none lost, none stored twice
    assert sorted(float(x) for x in t["initial.offset_m"]) == [float(x) for x in range(16)]
    assert all(not e for e in t["error"]), t["error"]
    rerun = {w[2] for w in _lines(tmp_path / "ran.log")[ran_before:] if w[0] == "start"}
    assert not rerun & before, sorted(rerun & before)  # nothing journaled ran again
    assert rerun | before == set(keys)
