"""Fault injection and kills: every fault is recorded in the results, the run finishes
(exit 0) and its file is written; kills and interrupts never leave a partial file under
the output name and never print a traceback.

Faults reach the runs that ``auvsim run`` makes in-process through the loop's explicit hooks
(:mod:`auvsim.loop.faults`: the sensors' NaN and outliers, the EKF covariance, the plant's
non-finite state or stall, an observer of each control step); the QP solver (failure codes, an
exception inside PIQP) and the HDF5 writer (a full disk) are wrapped (``monkeypatch``). Kills
are real signals to real subprocesses.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from auvsim.estimation import FLAG_GATED, FLAG_NOT_FINITE, FLAG_REPAIRED
from auvsim.loop.faults import Faults, injected
from auvsim.loop.simulate import check_state
from auvsim.mpc.base import Status
from auvsim.results.runfile import attr_value as _s
from auvsim.vehicle import IK, ITH, IU

SOLVED, STATUS_EXCEPTION, STATUS_NOT_RUN = Status.SOLVED, Status.EXCEPTION, Status.NOT_RUN

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper"
IALT = 0  # the altitude column of measurement/y (the only sensor of the paper scenarios)


# -- helpers ---------------------------------------------------------------------------------------


def paper_dict(stem: str, duration_s: float | None = None) -> dict:
    (path,) = PAPER.glob(f"{stem}*.yaml")
    d = yaml.safe_load(path.read_text(encoding="utf-8"))
    if duration_s is not None:
        d["duration_s"] = duration_s
    return d


def read_run(path: Path) -> dict:
    """Every dataset of a run file as an array, plus ``summary`` and ``attrs``."""
    out: dict = {}
    with h5py.File(path, "r") as f:
        assert _s(f.attrs["kind"]) == "run"
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
        out["summary"] = {k: _s(v) for k, v in f["summary"].attrs.items()}
        out["attrs"] = {k: _s(v) for k, v in f.attrs.items()}
    return out


def leftovers(directory: Path) -> list[Path]:
    return sorted(Path(directory).glob(".*.tmp-*"))


def no_traceback(text: str):
    assert "Traceback" not in text, text
    assert "Exception ignored" not in text, text


@pytest.fixture
def run_dict(cli, tmp_path):
    """``run_dict(data, name="run") -> (result, h5 path)``: write the scenario, ``auvsim run`` it in-process."""

    def _run(data: dict, name: str = "run"):
        sp = tmp_path / f"{name}.yaml"
        sp.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
        out = tmp_path / "out" / f"{name}.h5"
        res = cli("run", sp, "-o", out, "-q")
        return res, out

    return _run


def completed(res, out: Path) -> dict:
    """The run finished with exit 0, wrote its file (and no temporary file); its contents."""
    assert res.exit_code == 0, (res.stdout, res.stderr)
    no_traceback((res.stdout or "") + (res.stderr or ""))
    assert out.is_file()
    assert leftovers(out.parent) == []
    return read_run(out)


def assert_stopped(r: dict, reason: str, ref: float, dt: float, words: str):
    """An early stop: the verdict, its time, the rows up to and including the stopping state."""
    s = r["summary"]
    n = len(r["time_s"])
    assert s["verdict"] == reason
    assert words in s["end_detail"]
    assert s["end_time_s"] == pytest.approx(r["time_s"][-1])
    assert n == int(round(s["end_time_s"] / dt)) + 1
    assert n < int(round(yaml.safe_load(r["attrs"]["scenario_yaml"])["duration_s"] / dt))
    # the stopping state is the last row, recorded but not controlled
    assert check_state(r["plant/state"][-1], ref)[0] == reason
    assert all(check_state(x, ref) is None for x in r["plant/state"][:-1])
    assert r["solver/status"][-1] == STATUS_NOT_RUN and np.isnan(r["control/beta_rad"][-1])
    assert np.all(r["solver/status"][:-1] != STATUS_NOT_RUN)
    assert np.all(np.isfinite(r["control/beta_rad"][:-1]))
    for name in (
        "plant/state",
        "estimate/state",
        "control/beta_rad",
        "solver/status",
        "estimate/flags",
        "measurement/y",
        "step_time_s",
    ):
        assert len(r[name]) == n, name


# -- QP solver failures ------------------------------------------------------------------------------

# step -> injected failure; steps chosen where the previous plan's second move is inside the bound
# and differs from what the solver would have chosen (20, 21: two failures in a row)
QP_FAULTS = {20: -1, 21: -1, 30: -2, 40: -8, 50: "raise"}


class _RaisingSolver:
    """Stands in for PIQP's solver for one call: everything delegates, ``solve`` raises as PIQP does."""

    def __init__(self, real):
        self._real = real

    def __getattr__(self, name):
        return getattr(self._real, name)

    def solve(self):
        raise RuntimeError("injected: PIQP failed inside solve()")


@pytest.mark.parametrize("stem", ["fig2", "fig4"], ids=["lti", "ltv"])
def test_qp_failures_fall_back_to_the_shifted_tail(run_dict, monkeypatch, stem):
    import auvsim.mpc.piqp_backend as solver

    data = paper_dict(stem, duration_s=14)
    bmax = data["controller"]["beta_max_rad"]
    res0, out0 = run_dict(data, "baseline")
    base = completed(res0, out0)

    plans: list[np.ndarray] = []
    calls = {"n": 0}
    real_solve = solver.DenseQP.solve_leaving  # what solve() and the fused step both call

    def solve(self, *a, **k):
        k_step = calls["n"]
        calls["n"] += 1
        fault = QP_FAULTS.get(k_step)
        if fault is None:
            return real_solve(self, *a, **k)
        if fault == "raise":
            real = self._solver
            self._solver = _RaisingSolver(real)
            try:
                return real_solve(self, *a, **k)
            finally:
                self._solver = real
        return fault

    monkeypatch.setattr(solver.DenseQP, "solve_leaving", solve)
    with injected(Faults(control=lambda k, ctrl: plans.append(ctrl.plan.copy()))):
        res, out = run_dict(data, "faulty")
    r = completed(res, out)
    n = len(r["time_s"])
    assert n == 70 and calls["n"] == n  # one solve per step, all ran
    status = r["solver/status"]
    beta = r["control/beta_rad"]
    expected = {k: (STATUS_EXCEPTION if v == "raise" else v) for k, v in QP_FAULTS.items()}
    assert {int(k): int(status[k]) for k in np.flatnonzero(status != SOLVED)} == expected
    assert r["summary"]["qp_failures"] == len(QP_FAULTS)
    assert r["summary"]["verdict"] in (
        "converged",
        "converged, oscillating",
        "not converged",
        "unreliable",
    )  # ran to the end
    assert r["summary"]["end_time_s"] == pytest.approx(n * data["dt_s"])
    assert np.all(np.abs(beta) <= bmax)
    # before the first fault the run is the baseline bit for bit
    k0 = min(QP_FAULTS)
    np.testing.assert_array_equal(beta[:k0], base["control/beta_rad"][:k0])
    for k in QP_FAULTS:
        prev = plans[k - 1]
        tail = np.clip(np.r_[prev[1:], 0.0], -bmax, bmax)
        np.testing.assert_array_equal(plans[k], tail)  # the plan kept is the clipped shifted tail
        assert abs(prev[1]) < bmax
        assert beta[k] == prev[1]  # ... and its first move is applied
        assert np.isnan(r["solver/slack"][k]).all()
    # the fallback did change the input: at the first fault it is not what the solver chose
    assert abs(beta[k0] - base["control/beta_rad"][k0]) > 1e-3
    # after the exception the solver is set up again and solves the next step
    assert status[51] == SOLVED and r["solver/iterations"][51] > 0


def test_real_piqp_max_iterations_every_step(run_dict):
    """No injection: PIQP itself stops at max_iter = 1 on every step; the run still completes."""
    data = paper_dict("fig2", duration_s=6)
    data["controller"]["solver"] = {"max_iter": 1}
    r = completed(*run_dict(data))
    n = len(r["time_s"])
    assert n == 30
    assert np.all(r["solver/status"] == -1)
    assert r["summary"]["qp_failures"] == n
    # no plan was ever solved: the fallback is the (zero) initial plan
    np.testing.assert_array_equal(r["control/beta_rad"], 0.0)


# -- measurement faults ----------------------------------------------------------------------------


def _corrupt_measurements(faults: dict) -> tuple[Faults, dict]:
    """Corrupt the altitude reading that step ``k`` sees (reading ``k``: 0 before the loop)."""
    calls = {"n": 0}

    def measurement(j, y):
        assert j == calls["n"]
        calls["n"] += 1
        f = faults.get(j)
        if f is not None:
            y[IALT] = f(y[IALT])

    return Faults(measurement=measurement), calls


NAN_STEP, OUTLIER_STEP = 15, 25


def test_nan_and_outlier_measurements_are_rejected(run_dict):
    data = paper_dict("fig2", duration_s=10)
    faults, calls = _corrupt_measurements({NAN_STEP: lambda v: math.nan, OUTLIER_STEP: lambda v: v + 1000.0})
    with injected(faults):
        r = completed(*run_dict(data))
    n = len(r["time_s"])
    assert calls["n"] == n + 1  # one reading before the loop, one after each step
    flags = r["estimate/flags"]
    y = r["measurement/y"][:, IALT]
    assert np.isnan(y[NAN_STEP]) and y[OUTLIER_STEP] > 900  # the file shows what the sensor said
    assert flags[NAN_STEP] & FLAG_NOT_FINITE and not flags[NAN_STEP] & FLAG_GATED
    assert flags[OUTLIER_STEP] & FLAG_GATED and not flags[OUTLIER_STEP] & FLAG_NOT_FINITE
    assert np.count_nonzero(flags) == 2
    assert r["summary"]["measurements_rejected"] == 2
    assert r["summary"]["covariance_repairs"] == 0
    est, truth = r["estimate/state"], r["plant/state"]
    assert np.all(np.isfinite(est)) and np.all(np.isfinite(r["estimate/covariance_diag"]))
    assert np.max(np.abs(est[:, IK] - truth[:, IK])) < 0.5
    assert r["summary"]["end_time_s"] == pytest.approx(10.0)


def test_without_the_gate_the_outlier_is_accepted(run_dict):
    data = paper_dict("fig2", duration_s=10)
    data["estimator"]["gate_probability"] = None
    with injected(_corrupt_measurements({OUTLIER_STEP: lambda v: v + 1000.0})[0]):
        r = completed(*run_dict(data))
    k = OUTLIER_STEP
    assert r["estimate/flags"][k] == 0  # accepted: no flag
    assert r["summary"]["measurements_rejected"] == 0
    err = r["estimate/state"][k, IK] - r["plant/state"][k, IK]
    assert err > 20.0  # ... and it dragged the estimate far off the truth (tens of metres)
    assert np.max(np.abs(r["estimate/state"][:k, IK] - r["plant/state"][:k, IK])) < 0.5


# -- covariance faults --------------------------------------------------------------------------------


def _break_covariance(at: dict, skip_check: set = frozenset()) -> tuple[Faults, dict]:
    """After time update ``j`` (that of step ``j + 1``), apply ``at[j](P)``; for the updates in
    ``skip_check`` the covariance check before the measurement update is skipped."""
    calls = {"predict": 0}

    def covariance(j, P):
        assert j == calls["predict"]
        calls["predict"] += 1
        f = at.get(j)
        if f is not None:
            f(P)
        return j in skip_check

    return Faults(covariance=covariance), calls


def _indefinite(P):
    P[IK, IK] = -1.0  # symmetric, finite, one negative eigenvalue


def _nan(P):
    P[IK, ITH] = P[ITH, IK] = math.nan


def _asymmetric(P):
    P[IU, IK] += 1.0


@pytest.mark.parametrize("skip", [False, True], ids=["repaired-by-check", "repaired-by-update"])
def test_broken_covariance_is_repaired(run_dict, skip):
    data = paper_dict("fig2", duration_s=12)
    breaks = {9: _indefinite, 24: _nan, 39: _asymmetric}
    # skip=True: the check is bypassed for the indefinite one, so the update finds S <= 0 (code 3)
    faults, calls = _break_covariance(breaks, skip_check={9} if skip else set())
    with injected(faults):
        r = completed(*run_dict(data))
    n = len(r["time_s"])
    assert calls["predict"] == n - 1
    flags = r["estimate/flags"]
    steps = [j + 1 for j in breaks]
    assert [int(k) for k in np.flatnonzero(flags)] == steps
    assert all(flags[k] & FLAG_REPAIRED for k in steps)
    assert r["summary"]["covariance_repairs"] == len(breaks)
    assert r["summary"]["measurements_rejected"] == 0
    cov = r["estimate/covariance_diag"]
    assert np.all(np.isfinite(cov)) and np.all(cov > 0)
    est, truth = r["estimate/state"], r["plant/state"]
    assert np.all(np.isfinite(est))
    assert np.max(np.abs(est[:, IK] - truth[:, IK])) < 0.5
    assert r["summary"]["end_time_s"] == pytest.approx(12.0)
    # the NaN covariance was reset to the initial one: the surge variance is the initial 0.1**2
    # (the altitude update does not touch it), some 3000 times what it is one step before
    assert cov[25, IU] == pytest.approx(0.1**2, rel=1e-6) and cov[24, IU] < 1e-4


# -- the vehicle leaves its domain ---------------------------------------------------------------------


def test_flip_is_diverged_at_about_5_8_s(paper_run):
    _sp, h5, res = paper_run("fig3", None)
    no_traceback(res.stdout + res.stderr)
    r = read_run(h5)
    assert_stopped(r, "diverged", 50.0, 0.2, "flipped")
    assert r["summary"]["end_time_s"] == pytest.approx(5.8, abs=0.3)
    th = r["plant/state"][:, ITH]
    assert abs(th[-1]) > math.pi and np.all(np.abs(th[:-1]) <= math.pi)
    assert r["summary"]["headed_backward"] == "yes"


def test_floor_hit_is_collision(run_dict):
    # 5 m above a flat floor, nose down 0.6 rad, rudder limited to 0.01 rad: cannot pull up
    data = paper_dict("fig2", duration_s=60)
    data.update(seafloor={"model": "flat"}, initial={"offset_m": -45.0, "pitch_rad": -0.6})
    data["controller"]["beta_max_rad"] = 0.01
    r = completed(*run_dict(data))
    assert_stopped(r, "collision", 50.0, 0.2, "altitude")
    assert r["plant/altitude_m"][-1] <= 0 and np.all(r["plant/altitude_m"][:-1] > 0)
    assert 1.0 < r["summary"]["end_time_s"] < 20.0


def test_stall_is_stalled(run_dict):
    # creeping at 0.06 m/s with a strong initial pitch rate: the surge speed falls below 0.05 m/s
    data = paper_dict("fig2", duration_s=30)
    data.update(
        cruise_speed_mps=0.06,
        seafloor={"model": "flat"},
        initial={"offset_m": 0.0, "surge_mps": 0.06, "pitch_rate_radps": 2.0},
    )
    r = completed(*run_dict(data))
    assert_stopped(r, "stalled", 50.0, 0.2, "surge speed")
    assert r["plant/state"][-1, IU] < 0.05 and np.all(r["plant/state"][:-1, IU] >= 0.05)


@pytest.mark.parametrize("fault", ["nan", "stall"])
def test_plant_fault_mid_run(run_dict, fault):
    """The plant's state made non-finite (or its surge speed killed) after step 24: stop at step 25."""

    def plant(k, z):
        if k == 24:
            if fault == "nan":
                z[1] = math.nan
            else:
                z[IU] = 0.01

    with injected(Faults(plant=plant)):
        r = completed(*run_dict(paper_dict("fig2", duration_s=20)))
    reason, words = ("diverged", "not finite") if fault == "nan" else ("stalled", "surge speed")
    assert_stopped(r, reason, 50.0, 0.2, words)
    assert len(r["time_s"]) == 26 and r["summary"]["end_time_s"] == pytest.approx(5.0)
    # the summary figures of a run with a non-finite last row are still numbers
    assert math.isfinite(r["summary"]["rms_error_m"]) and math.isfinite(r["summary"]["min_altitude_m"])


def test_heading_backward_is_flagged_without_stopping(run_dict):
    data = paper_dict("fig2", duration_s=20)
    r = completed(*run_dict(data))
    s = r["summary"]
    th, t = r["plant/state"][:, ITH], r["time_s"]
    back = np.abs(th) > math.pi / 2
    assert back.any() and not back[-1]
    assert s["headed_backward"] == "yes"
    assert s["backward_first_time_s"] == pytest.approx(t[np.argmax(back)])
    assert s["backward_duration_s"] == pytest.approx(back.sum() * 0.2)
    assert 0 < s["backward_duration_s"] < 20
    assert s["verdict"] in ("converged", "converged, oscillating", "not converged")  # not stopped
    assert s["end_time_s"] == pytest.approx(20.0) and len(t) == 100


# -- kills and interrupts of real processes -------------------------------------------------------


# The wrapped commands below are ``auvsim`` itself (``auvsim.app.cli.main``, what the console script
# runs) with one product function wrapped to say, through a file in the working folder, that a phase
# has been reached; the test waits on that file, never for a fixed time. ``-c``: the pool's workers
# do not run the code again (they do not import the parent's ``__main__``).
_MAIN = """
from auvsim.app.cli import main
sys.argv = ["auvsim"] + sys.argv[1:]
main()
"""

# ``auvsim run`` that touches ``simulating`` when its closed loop has run 20 control steps (the loop
# asks ``interrupt.requested()`` once a step) and goes on simulating; at exit it writes the number
# of steps run to ``steps``
MARK_SIMULATING = (
    """
import atexit, sys
from pathlib import Path
import auvsim.core.interrupt as interrupt
real = interrupt.requested
steps = [0]
def requested():
    steps[0] += 1
    if steps[0] == 20:
        Path("simulating").touch()
    return real()
interrupt.requested = requested
atexit.register(lambda: Path("steps").write_text(str(steps[0])))
"""
    + _MAIN
)

# ``auvsim run`` whose writer, once its temporary file holds three datasets, touches ``writing`` and
# holds there until a signal comes (SIGKILL ends it there; SIGINT sets the flag of auvsim.core.interrupt
# and the write goes on)
HOLD_WRITE = (
    """
import sys, time
from pathlib import Path
import auvsim.core.interrupt as interrupt
import auvsim.results.runfile as r
real = r._ds
written = [0]
def held(*a, **k):
    d = real(*a, **k)
    written[0] += 1
    if written[0] == 3:
        Path("writing").touch()
        while not interrupt.requested():
            time.sleep(0.01)
    return d
r._ds = held
"""
    + _MAIN
)

# ``auvsim sweep`` whose parent, once it has added its third finished case to the output, touches
# ``three-cases`` and holds there (its workers go on with the cases in flight) until a signal comes:
# the signal comes after three cases, and before the sweep can finish, however slow the machine
HOLD_AFTER_THIRD_CASE = (
    """
import sys, time
from pathlib import Path
import auvsim.core.interrupt as interrupt
from auvsim.app.sweep.store import SweepFile
real = SweepFile.add
added = [0]
def add(self, *a, **k):
    real(self, *a, **k)
    added[0] += 1
    if added[0] == 3:
        Path("three-cases").touch()
        while not interrupt.requested():
            time.sleep(0.01)
SweepFile.add = add
"""
    + _MAIN
)

# only a hang guard (pytest-timeout is the other): these processes end within seconds of the signal
# (or, KILL_IN_WRITE, of their third case), however loaded the machine
HANG_S = 300


def _wrapped(code: str, *args) -> list[str]:
    return [sys.executable, "-c", code, *map(str, args)]


def _long_scenario(tmp_path: Path, duration_s=50000) -> Path:
    sp = tmp_path / "long.yaml"
    sp.write_text(yaml.safe_dump(paper_dict("fig2", duration_s=duration_s)), encoding="utf-8")
    return sp


def _signal_group(proc, sig):
    """Send ``sig`` to the process group (as a terminal does) and collect the output."""
    os.killpg(proc.pid, sig)
    return proc.communicate(timeout=HANG_S)


def _reap(proc):
    """Kill and wait for a process group that is still running, and close its pipes (a pipe left
    open after a failed check is a ResourceWarning in whichever later test collects it)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    for pipe in (proc.stdout, proc.stderr):
        if pipe is not None:
            pipe.close()


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_signal_while_simulating(tmp_path, wait_until, sig):
    """Signal ``auvsim run`` mid-simulation: once its closed loop has run 20 steps (of 250,000: it is
    still simulating when the signal comes, wherever in the loop that is). Ctrl-C stops the loop,
    not only the writing of its results."""
    sp = _long_scenario(tmp_path)
    d = yaml.safe_load(sp.read_text(encoding="utf-8"))
    n_steps = round(d["duration_s"] / d["dt_s"])
    out = tmp_path / "res" / "long.h5"
    proc = subprocess.Popen(
        _wrapped(MARK_SIMULATING, "run", sp, "-o", out, "-q"),
        cwd=tmp_path,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_until((tmp_path / "simulating").exists, proc, "the closed loop ran 20 steps")
        assert proc.poll() is None
        stdout, stderr = _signal_group(proc, sig)
    finally:
        _reap(proc)
    assert not out.exists()
    assert leftovers(out.parent) == []  # killed before the writer began: no temporary file either
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 130, stderr
        no_traceback(stdout + stderr)
        assert "interrupted" in stderr and "nothing was written" in stderr
        assert len(stderr.strip().splitlines()) <= 3 and len(stderr) < 400
        assert int((tmp_path / "steps").read_text()) < n_steps  # stopped at the signal, not at the end


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_signal_while_writing(tmp_path, wait_until, sig):
    """Signal ``auvsim run`` while it writes its temporary file (held after its third dataset)."""
    sp = tmp_path / "short.yaml"
    sp.write_text(yaml.safe_dump(paper_dict("fig2", duration_s=4)), encoding="utf-8")
    out = tmp_path / "res" / "short.h5"
    proc = subprocess.Popen(
        _wrapped(HOLD_WRITE, "run", sp, "-o", out, "-q"),
        cwd=tmp_path,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_until((tmp_path / "writing").exists, proc, "the writer wrote three datasets")
        assert leftovers(out.parent)  # the temporary file is being written
        stdout, stderr = _signal_group(proc, sig)
    finally:
        _reap(proc)
    assert not out.exists()  # never a partial file under the output name
    left = [p.name for p in leftovers(out.parent)]
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
        # a hard kill cannot clean up: the stale temporary file of that process remains
        assert left == [f".short.h5.tmp-{proc.pid}"]
    else:
        assert proc.returncode == 130, stderr
        no_traceback(stdout + stderr)
        assert "interrupted" in stderr
        assert left == []


# 6 cases: the tests interrupt after the third is in the output and need some left for --resume
# (10 cases until issue 34's round 5; the reference and every resume ran all of them)
SWEEP_OFFSETS = "0:25:5"
SWEEP_CASES = 6


@pytest.fixture(scope="module")
def sweep_scenario(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    sp = d / "sw.yaml"
    # LTV from 0-25 m, 200 s a case (1000 steps, about 0.1 s): the verdicts a resumed sweep must give
    # again, and the workers still busy with the cases in flight when a test signals the sweep
    sp.write_text(yaml.safe_dump(paper_dict("fig4", duration_s=200)), encoding="utf-8")
    return sp


@pytest.fixture(scope="module")
def uninterrupted_sweep(sweep_scenario):
    """The same sweep run to the end: the reference (the same ``auvsim sweep`` command, in-process, on one
    worker)."""
    from typer.testing import CliRunner

    from auvsim.app.cli import app

    out = sweep_scenario.parent / "reference.h5"
    res = CliRunner().invoke(app, [str(a) for a in _sweep_args(sweep_scenario, out, workers=1)])
    assert res.exit_code == 0, (res.stdout, res.stderr)
    cases = _sweep_cases(out)
    assert len(cases) == SWEEP_CASES, cases
    return cases


def _sweep_cases(path: Path) -> dict:
    """key -> (offset, verdict) of the rows of a sweep file; checks it is readable and its groups."""
    from auvsim.results.runfile import open_results

    with open_results(path) as f:
        assert _s(f.attrs["kind"]) == "sweep"
        rows = f["cases"][:]
        keys = [k.decode() for k in rows["key"]]
        assert len(keys) == len(set(keys)), "a case appears twice"
        assert set(keys) == set(f["cases_data"])
        for k in keys:
            assert "summary" in f["cases_data"][k] and "time_s" in f["cases_data"][k]
        return {k: (float(r["initial.offset_m"]), r["verdict"].decode()) for k, r in zip(keys, rows)}


def _sweep_args(scenario: Path, out: Path, *extra, workers: int = 2) -> list:
    """The sweep's command line; two workers where a test signals the sweep's process group, one
    where the workers are not the point (fewer processes to start)."""
    return ["sweep", scenario, "--offsets", SWEEP_OFFSETS, "--workers", workers, "-o", out, "-q", *extra]


def _check_interrupted_file(out: Path, reference: dict) -> list[str]:
    """What is wrong with an interrupted sweep's output (it must hold the finished cases only)."""
    problems = []
    with h5py.File(out, "r") as f:  # readable
        if bool(f.attrs["complete"]):
            problems.append("marked complete")
        keys = [k.decode() for k in f["cases"]["key"]]
        groups = set(f["cases_data"])
    bad = [k for k in keys if k not in reference]
    if bad:
        problems.append(f"rows whose key is not a case of the sweep: {bad!r} (rows {keys!r})")
    if len(keys) != len(set(keys)):
        problems.append(f"a case appears twice: {keys!r}")
    if not set(keys) <= groups:
        problems.append(f"rows without data: {sorted(set(keys) - groups)!r}")
    return problems


@pytest.mark.parametrize(
    "sig",
    # SIGKILL then --resume in the everyday profile: tests/test_sweep.py's test_resume_after_sigkill
    [signal.SIGINT, pytest.param(signal.SIGKILL, marks=pytest.mark.thorough)],
    ids=["SIGINT", "SIGKILL"],
)
def test_signal_during_sweep_then_resume(cli, sweep_scenario, uninterrupted_sweep, tmp_path, wait_until, sig):
    """A real signal to the sweep's whole process group (as a terminal sends Ctrl-C) after three
    cases are finished (the parent holds once it has added the third to the output, the workers go
    on with the cases in flight), then ``--resume`` (in-process)."""
    out = tmp_path / "sweep.h5"
    journal = out.with_name(out.name + ".journal")
    args = _sweep_args(sweep_scenario, out)
    proc = subprocess.Popen(
        _wrapped(HOLD_AFTER_THIRD_CASE, *args),
        cwd=tmp_path,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_until((tmp_path / "three-cases").exists, proc, "three cases were added to the output")
        stdout, stderr = _signal_group(proc, sig)  # the whole group: the workers get it too
    finally:
        _reap(proc)
    if sig == signal.SIGINT:
        no_traceback(stdout + stderr)
        assert proc.returncode == 130, stderr
        assert "interrupted" in stderr and "--resume" in stderr
        assert len(stderr.strip().splitlines()) <= 3
        assert _check_interrupted_file(out, uninterrupted_sweep) == []
        done = _sweep_cases(out)  # the finished cases, with their data
        assert 3 <= len(done) < SWEEP_CASES
        # every case in the file is in the journal (which may hold one more, finished as the signal came)
        assert set(done) <= {p.stem for p in journal.glob("c*.h5")}
    else:
        assert proc.returncode == -signal.SIGKILL
        assert len(list(journal.glob("c*.h5"))) >= 3
    res = cli(*_sweep_args(sweep_scenario, out, "--resume", workers=1))
    assert res.exit_code == 0, res.stderr
    no_traceback(res.stdout + res.stderr)
    assert _sweep_cases(out) == uninterrupted_sweep  # the same keys, offsets and verdicts
    with h5py.File(out, "r") as f:
        assert bool(f.attrs["complete"])
    assert not journal.exists()


# ``auvsim sweep`` that kills itself (SIGKILL) while it adds its third case to the output: the case's
# group is copied, the table not yet grown, nothing flushed
KILL_IN_WRITE = """
import os, signal, sys
import h5py
real = h5py.Dataset.resize
seen = [0]
def resize(self, *a, **k):
    if self.name == "/cases":
        seen[0] += 1
        if seen[0] == 3:
            os.kill(os.getpid(), signal.SIGKILL)
    return real(self, *a, **k)
h5py.Dataset.resize = resize
from auvsim.app.cli import main
sys.argv = ["auvsim"] + sys.argv[1:]
main()
"""


def test_kill_while_adding_a_case_then_resume(cli, sweep_scenario, uninterrupted_sweep, tmp_path):
    """A sweep killed in the middle of a write to its output (CI once got an output that opened and
    then failed with "addr overflow"). ``--resume`` (in-process) does not trust an output its writer
    did not close: it moves it to ``.unreadable`` and rebuilds it from the journal, then runs the
    missing cases."""
    out = tmp_path / "sweep.h5"
    journal = out.with_name(out.name + ".journal")
    args = _sweep_args(sweep_scenario, out)
    proc = subprocess.Popen(
        _wrapped(KILL_IN_WRITE, *args),
        cwd=tmp_path,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        proc.communicate(timeout=HANG_S)
    finally:
        _reap(proc)
    with contextlib.suppress(ProcessLookupError):  # a worker the lifeline has not ended yet
        os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    assert len(list(journal.glob("c*.h5"))) >= 3
    res = cli(*_sweep_args(sweep_scenario, out, "--resume", workers=1))
    assert res.exit_code == 0, res.stderr
    no_traceback(res.stdout + res.stderr)
    assert out.with_name(out.name + ".unreadable").is_file()
    assert "was not closed by its writer" in res.stderr and ".unreadable" in res.stderr
    assert _sweep_cases(out) == uninterrupted_sweep
    assert not journal.exists()


@pytest.mark.parametrize("where", ["after-copying-the-case-data", "after-growing-the-table"])
def test_interrupt_while_adding_a_case_then_resume(
    cli, sweep_scenario, uninterrupted_sweep, tmp_path, monkeypatch, where
):
    """Ctrl-C can arrive at any bytecode of the parent, also while it adds a finished case to the
    output (``SweepFile._copy_in``: copy the group, grow the table, fill the row). Emulated here by
    raising KeyboardInterrupt at those points for the third case; then ``--resume``."""
    real_resize, real_write = h5py.Dataset.resize, h5py.Dataset.write_direct
    seen = {"n": 0}

    def third(self):
        if self.name == "/cases":
            seen["n"] += 1
            if seen["n"] == 3:
                raise KeyboardInterrupt

    def resize(self, *a, **k):
        if where == "after-copying-the-case-data":
            third(self)
        return real_resize(self, *a, **k)

    def write_row(self, *a, **k):  # the row is written with write_direct
        if where == "after-growing-the-table":
            third(self)
        return real_write(self, *a, **k)

    monkeypatch.setattr(h5py.Dataset, "resize", resize)
    monkeypatch.setattr(h5py.Dataset, "write_direct", write_row)
    out = tmp_path / "sweep.h5"
    res = cli(*_sweep_args(sweep_scenario, out, workers=1))
    monkeypatch.undo()
    assert seen["n"] == 3
    assert res.exit_code == 130, res.stderr
    no_traceback(res.stdout + res.stderr)
    problems = [f"after the interrupt: {p}" for p in _check_interrupted_file(out, uninterrupted_sweep)]
    res = cli(*_sweep_args(sweep_scenario, out, "--resume", workers=1))
    if res.exit_code != 0:
        problems.append(f"--resume exit {res.exit_code}: {res.stderr}")
    else:
        with h5py.File(out, "r") as f:
            keys = [k.decode() for k in f["cases"]["key"]]
        if sorted(keys) != sorted(uninterrupted_sweep):
            problems.append(f"after --resume the rows are {sorted(keys)!r}, expected {sorted(uninterrupted_sweep)!r}")
        from auvsim.app.sweep import load_sweep_state, roa_table_rows

        with h5py.File(out, "r") as f:
            state, facts = load_sweep_state(f, str(sweep_scenario))
        (roa,) = roa_table_rows(state)
        if facts["grid_done"] != facts["grid_cases"] or roa["cases"] != len(uninterrupted_sweep):
            problems.append(
                f"after --resume the sweep counts {facts['grid_done']} grid cases of {facts['grid_cases']}; "
                f"region of attraction {roa['roa_grid']} from {roa['cases']} cases"
            )
    assert not problems, "\n".join(problems)


# -- output paths --------------------------------------------------------------------------------------


@pytest.fixture
def short_run(tmp_path):
    sp = tmp_path / "short.yaml"
    sp.write_text(yaml.safe_dump(paper_dict("fig2", duration_s=2)), encoding="utf-8")
    return sp


def test_missing_output_directories_are_created(cli, short_run, tmp_path):
    out = tmp_path / "a" / "b" / "c" / "run.h5"
    assert not out.parent.parent.parent.exists()
    r = completed(cli("run", short_run, "-o", out, "-q"), out)
    assert len(r["time_s"]) == 10


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_output_directory_under_a_regular_file(cli, short_run, tmp_path, command):
    blocker = tmp_path / "blocker"
    blocker.write_bytes(b"not a directory")
    out = blocker / "sub" / "run.h5"
    extra = ["--offsets", "0:5:5", "--workers", "1"] if command == "sweep" else []
    res = cli(command, short_run, "-o", out, "-q", *extra)
    assert res.exit_code == 2, (res.stdout, res.stderr)
    no_traceback(res.stdout + res.stderr)
    msg = " ".join(res.stderr.split())
    assert "error" in msg and "cannot create directory" in msg and "blocker" in msg
    assert blocker.read_bytes() == b"not a directory"
    assert leftovers(tmp_path) == []


def _enospc(*_a, **_k):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _fail_mid_write(monkeypatch):
    import auvsim.results.runfile as results

    real = results._ds
    n = {"n": 0}

    def ds(*a, **k):
        n["n"] += 1
        if n["n"] == 6:  # the temporary file exists and holds five datasets
            _enospc()
        return real(*a, **k)

    monkeypatch.setattr(results, "_ds", ds)


def _fail_open(monkeypatch):
    monkeypatch.setattr(h5py, "File", _enospc)


def _fail_close(monkeypatch):
    class File(h5py.File):
        def close(self):
            super().close()  # HDF5 flushes on close: the disk fills up there
            _enospc()

    real = h5py.File

    def opener(name, mode="r", *a, **k):
        return File(name, mode, *a, **k) if mode == "w" else real(name, mode, *a, **k)

    monkeypatch.setattr(h5py, "File", opener)


def _fail_permission(monkeypatch):
    def denied(*_a, **_k):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))

    monkeypatch.setattr(h5py, "File", denied)


@pytest.mark.parametrize(
    "inject, words",
    [
        (_fail_mid_write, "No space left on device"),
        (_fail_open, "No space left on device"),
        (_fail_close, "No space left on device"),
        (_fail_permission, "Permission denied"),
    ],
    ids=["dataset-write", "open", "close", "permission"],
)
@pytest.mark.parametrize("existing", [False, True], ids=["new", "force-over-old"])
def test_write_failure_is_bad_output_and_leaves_nothing(cli, short_run, tmp_path, monkeypatch, inject, words, existing):
    out = tmp_path / "res" / "run.h5"
    args = ["run", short_run, "-o", out, "-q"]
    if existing:
        out.parent.mkdir()
        out.write_bytes(b"previous results")
        args.append("--force")
    inject(monkeypatch)
    res = cli(*args)
    assert res.exit_code == 2, (res.stdout, res.stderr)
    no_traceback(res.stdout + res.stderr)
    msg = " ".join(res.stderr.split())
    assert "cannot write results" in msg and words in msg and "run.h5" in msg
    if existing:
        assert out.read_bytes() == b"previous results"
    else:
        assert not out.exists()
    assert leftovers(out.parent) == []


def test_existing_output_without_force_is_left_unchanged(cli, short_run, tmp_path):
    out = tmp_path / "run.h5"
    out.write_bytes(b"precious")
    os.utime(out, (1_000_000_000, 1_000_000_000))
    res = cli("run", short_run, "-o", out, "-q")
    assert res.exit_code == 2
    no_traceback(res.stdout + res.stderr)
    assert "already exists" in res.stderr and "--force" in res.stderr
    assert out.read_bytes() == b"precious" and out.stat().st_mtime == 1_000_000_000
    assert leftovers(tmp_path) == []
