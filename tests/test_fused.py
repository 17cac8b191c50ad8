"""The fused control step (auvsim.loop.control_step) against the separate phases and the pure-Python path.

The fused step calls the kernels the separate phases call, in the same order: runs agree to
1e-12 (in fact bit for bit) with and without faults. A run with AUVSIM_NUMBA=0 agrees with the
compiled run to 1e-12. No timings are asserted.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auvsim.estimation import FLAG_NOT_FINITE, FLAG_REPAIRED
from auvsim.estimation.ekf import REPAIR_THEN_DONE, REPAIR_THEN_UPDATE, ekf_cycle
from auvsim.loop.faults import Faults, injected
from auvsim.loop.simulate import compiled_form, simulate
from auvsim.loop.system import build
from auvsim.mpc.base import Status
from auvsim.scenario import scenario_from_dict
from auvsim.vehicle import IK

ROOT = Path(__file__).resolve().parents[1]
RTOL = 1e-12
FLOATS = ("state", "estimate", "covariance_diag", "measurement", "beta_rad", "input_weight", "slack", "nees", "nis")
INTS = ("status", "iterations", "est_flags")

CASES = {
    "ltv-sdw": {"controller": {"model": "ltv", "weights": {"mode": "state_dependent"}}, "initial": {"offset_m": 50.0}},
    "lti": {"controller": {"model": "lti", "weights": {"mode": "constant"}}, "initial": {"offset_m": 20.0}},
    "ltv-options": {
        "controller": {
            "model": "ltv",
            "weights": {"mode": "constant", "dbeta": 50.0},
            "beta_rate_max_radps": 0.5,
            "ltv": {"trust_region_rad": 0.3},
            "state_bounds": {"pitch_max_rad": 0.4, "altitude_min_m": 30.0},
        },
        "initial": {"offset_m": 30.0},
    },
    "lti-rk4-filter": {
        "controller": {"model": "lti", "weights": {"mode": "state_dependent"}},
        "estimator": {"discretisation": "rk4"},
        "initial": {"offset_m": 30.0},
    },
    "ltv-truth-daqp": {
        "controller": {"model": "ltv", "weights": {"mode": "constant"}, "qp_solver": "daqp"},
        "estimator": {"kind": "truth"},
        "initial": {"offset_m": 30.0},
    },
}


def scenario(case: str, duration_s: float = 16.0):
    d = json.loads(json.dumps(CASES[case]))
    if d["controller"].get("qp_solver") == "daqp":
        pytest.importorskip("daqp")
    return scenario_from_dict({"name": case, "seed": 4, "duration_s": duration_s, "dt_s": 0.2, **d}, "test")


def run(case: str, fused: bool, duration_s: float = 16.0, faults=None):
    """The case through the compiled loop (``fused``: the controller and the filter declare
    their compiled forms) or every part through its Python methods."""
    system = build(scenario(case, duration_s))
    assert compiled_form(system.controller) is not None
    assert system.ekf is None or compiled_form(system.ekf) is not None
    return simulate(system, faults=faults, compiled=fused)


def assert_same(a, b):
    assert a.n == b.n and a.end_reason == b.end_reason
    for k in FLOATS:
        np.testing.assert_allclose(getattr(a, k), getattr(b, k), rtol=RTOL, atol=1e-300, err_msg=k)
    for k in INTS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


@pytest.mark.parametrize("case", list(CASES))
def test_fused_step_equals_the_separate_phases(case):
    assert_same(run(case, True), run(case, False))


def test_qp_failures_through_the_fused_step(monkeypatch):
    """A failing solver (codes and an exception) falls back to the shifted tail exactly as in the
    separate phases: the same statuses, inputs and NaN slacks."""
    import auvsim.mpc.piqp_backend as solver

    real = solver.DenseQP.solve_leaving  # what solve() and the fused step both call
    faults = {10: -1, 11: -2, 20: "raise"}

    calls = {"n": 0}

    def solve(self, *a, **k):
        f = faults.get(calls["n"])
        calls["n"] += 1
        if f == "raise":
            self.ready = False
            return Status.EXCEPTION
        return real(self, *a, **k) if f is None else f

    monkeypatch.setattr(solver.DenseQP, "solve_leaving", solve)
    a = run("ltv-sdw", True)
    calls["n"] = 0
    b = run("ltv-sdw", False)
    assert_same(a, b)
    assert [int(k) for k in np.flatnonzero(a.status != Status.SOLVED)] == [10, 11, 20]
    assert np.isnan(a.slack[[10, 11, 20]]).all() and np.isfinite(a.input_weight[[10, 11, 20]]).all()


def test_measurement_and_covariance_faults_through_the_fused_step():
    """A NaN altitude is rejected, a broken covariance is repaired, as in the separate phases
    (the faults through the hooks; the control step stays fused, its filter sees them)."""
    state = {}

    def measurement(j, y):
        if j == 7:
            y[0] = math.nan

    def plant(k, z):  # the covariance broken between two steps (after the records)
        ekf = state["ekf"]
        if k == 14:
            ekf.cov[IK, IK] = -1.0
        elif k == 24:
            ekf.cov[0, 1] = math.nan

    out = []
    for fused in (True, False):
        system = build(scenario("ltv-sdw"))
        state["ekf"] = system.ekf
        steps = []
        with injected(
            Faults(measurement=measurement, plant=plant, control=lambda k, ctrl: steps.append(float(ctrl.u_prev)))  # noqa: B023 (called within this iteration)
        ):
            out.append(simulate(system, compiled=fused))
        assert len(steps) == out[-1].n and steps == list(out[-1].beta_rad)  # the control hook saw every step
    a, b = out
    assert_same(a, b)
    assert a.est_flags[7] & FLAG_NOT_FINITE
    assert a.est_flags[15] & FLAG_REPAIRED and a.est_flags[25] & FLAG_REPAIRED
    assert np.isfinite(a.covariance_diag).all()


def test_ekf_cycle_asks_for_the_repairs():
    system = build(scenario("ltv-sdw"))
    ekf = system.ekf
    y = system.sensors.H @ ekf.x
    ekf.cov[IK, IK] = -1.0
    r = ekf_cycle(0, ekf._vehicle[0], ekf.arena.buf, ekf.slots, 0.0, y, 0.0)
    assert r == REPAIR_THEN_UPDATE
    ekf.cov[:] = -np.eye(6)  # S not positive definite in the update
    r = ekf_cycle(1, ekf._vehicle[0], ekf.arena.buf, ekf.slots, 0.0, y, 0.0)
    assert r == FLAG_REPAIRED | REPAIR_THEN_DONE


def test_a_part_without_a_compiled_form_is_stepped_by_its_methods(monkeypatch):
    """A controller or filter that declares no compiled form (a subclass that changes the step
    says so with ``compiled()`` -> None) gets the separate phases: its methods run, and with
    nothing changed the numbers are the fused step's bit for bit."""
    from auvsim.estimation.ekf import EKF
    from auvsim.mpc.linear import MPC

    ref = run("ltv-sdw", True)
    for cls, name in ((EKF, "predict"), (MPC, "step")):
        calls = {"n": 0}
        real = getattr(cls, name)

        def wrapper(self, *a, _real=real, _calls=calls):
            _calls["n"] += 1
            return _real(self, *a)

        monkeypatch.setattr(cls, name, wrapper)
        monkeypatch.setattr(cls, "compiled", lambda self: None)
        system = build(scenario("ltv-sdw"))
        assert compiled_form(system.controller if cls is MPC else system.ekf) is None
        tr = simulate(system)
        assert calls["n"] == (tr.n if cls is MPC else tr.n - 1), name
        assert_same(tr, ref)
        monkeypatch.undo()


def test_the_covariance_hook_moves_the_filter_to_its_methods():
    """With a covariance hook the filter is stepped by ``step_flags`` (the hook sees every time
    update), while the controller's step stays compiled; a hook that changes nothing changes
    no number."""
    seen = []
    tr = run("ltv-sdw", True, faults=Faults(covariance=lambda j, cov: seen.append(j) or False))
    assert seen == list(range(tr.n - 1))
    assert_same(tr, run("ltv-sdw", True))


_PURE = """
import sys, numpy as np
sys.path.insert(0, {tests!r})
import test_fused as t
tr = t.run({case!r}, True, 8.0)
np.savez({out!r}, **{{k: getattr(tr, k) for k in t.FLOATS + t.INTS}})
"""


@pytest.mark.parametrize("case", ["ltv-sdw", "ltv-options"])
def test_pure_python_equals_compiled(case, tmp_path):
    out = tmp_path / "pure.npz"
    code = _PURE.format(tests=str(ROOT / "tests"), case=case, out=str(out))
    env = dict(os.environ, AUVSIM_NUMBA="0", PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900, env=env)
    assert res.returncode == 0, res.stderr
    pure = np.load(out)
    tr = run(case, True, 8.0)
    for k in FLOATS:
        np.testing.assert_allclose(getattr(tr, k), pure[k], rtol=RTOL, atol=1e-300, err_msg=k)
    for k in INTS:
        np.testing.assert_array_equal(getattr(tr, k), pure[k], err_msg=k)


@pytest.mark.parametrize("case", ["lti", "ltv-options", "lti-rk4-filter"])
def test_qp_hessian_is_exactly_symmetric(case):
    """DAQP reads H through its C-ordered view (no copy): that is H only if H is symmetric."""
    system = build(scenario(case, 4.0))
    simulate(system)
    H = system.controller.qp.H
    np.testing.assert_array_equal(H, H.T)
