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

import auvsim.loop.control_step as fused_mod
from auvsim.estimation import FLAG_NOT_FINITE, FLAG_REPAIRED
from auvsim.estimation.ekf import REPAIR_THEN_DONE, REPAIR_THEN_UPDATE, ekf_cycle
from auvsim.loop.simulate import simulate
from auvsim.mpc.base import Status
from auvsim.scenario import scenario_from_dict
from auvsim.loop.system import build
from auvsim.vehicle import IK

ROOT = Path(__file__).resolve().parents[1]
RTOL = 1e-12
FLOATS = ("state", "estimate", "covariance_diag", "measurement", "beta_rad", "input_weight", "slack", "nees", "nis")
INTS = ("status", "iterations", "est_flags")

CASES = {
    "ltv-sdw": {"controller": {"model": "ltv", "weights": {"mode": "state_dependent"}}, "initial": {"offset_m": 50.0}},
    "lti": {"controller": {"model": "lti", "weights": {"mode": "constant"}}, "initial": {"offset_m": 20.0}},
    "ltv-options": {"controller": {"model": "ltv", "weights": {"mode": "constant", "dbeta": 50.0},
                                   "beta_rate_max_radps": 0.5, "ltv": {"trust_region_rad": 0.3},
                                   "state_bounds": {"pitch_max_rad": 0.4, "altitude_min_m": 30.0}},
                    "initial": {"offset_m": 30.0}},
    "lti-rk4-filter": {"controller": {"model": "lti", "weights": {"mode": "state_dependent"}},
                       "estimator": {"discretisation": "rk4"}, "initial": {"offset_m": 30.0}},
    "ltv-truth-daqp": {"controller": {"model": "ltv", "weights": {"mode": "constant"}, "qp_solver": "daqp"},
                       "estimator": {"kind": "truth"}, "initial": {"offset_m": 30.0}},
}


def scenario(case: str, duration_s: float = 16.0):
    d = json.loads(json.dumps(CASES[case]))
    if d["controller"].get("qp_solver") == "daqp":
        pytest.importorskip("daqp")
    return scenario_from_dict({"name": case, "seed": 4, "duration_s": duration_s, "dt_s": 0.2, **d}, "test")


def run(case: str, fused: bool, duration_s: float = 16.0):
    system = build(scenario(case, duration_s))
    assert fused_mod.fusable(system.controller, system.ekf)
    if fused:
        return simulate(system)
    real = fused_mod.fusable
    fused_mod.fusable = lambda ctrl, ekf: False  # the separate phases
    try:
        return simulate(system)
    finally:
        fused_mod.fusable = real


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

    real = solver.DenseQP.solve
    faults = {10: -1, 11: -2, 20: "raise"}

    calls = {"n": 0}

    def solve(self, *a, **k):
        f = faults.get(calls["n"])
        calls["n"] += 1
        if f == "raise":
            self.ready = False
            return Status.EXCEPTION
        return real(self, *a, **k) if f is None else f

    monkeypatch.setattr(solver.DenseQP, "solve", solve)
    a = run("ltv-sdw", True)
    calls["n"] = 0
    b = run("ltv-sdw", False)
    assert_same(a, b)
    assert [int(k) for k in np.flatnonzero(a.status != Status.SOLVED)] == [10, 11, 20]
    assert np.isnan(a.slack[[10, 11, 20]]).all() and np.isfinite(a.input_weight[[10, 11, 20]]).all()


def test_measurement_and_covariance_faults_through_the_fused_step(monkeypatch):
    """A NaN altitude is rejected, a broken covariance is repaired, as in the separate phases."""
    import auvsim.world.plant as plant
    import auvsim.world.sensors as sensors

    real_measure, real_step = sensors.Sensors.measure, plant.Plant.step
    state = {}

    def measure(self, x):
        y = real_measure(self, x)
        state["m"] = state.get("m", 0) + 1
        if state["m"] == 8:
            y[0] = math.nan
        return y

    def step(self, z, beta, xi):  # the covariance broken between two steps (after the records)
        out = real_step(self, z, beta, xi)
        state["p"] = state.get("p", 0) + 1
        ekf = state["ekf"]
        if state["p"] == 15:
            ekf.cov[IK, IK] = -1.0
        elif state["p"] == 25:
            ekf.cov[0, 1] = math.nan
        return out

    monkeypatch.setattr(sensors.Sensors, "measure", measure)
    monkeypatch.setattr(plant.Plant, "step", step)
    out = []
    for fused in (True, False):
        state.clear()
        system = build(scenario("ltv-sdw"))
        state["ekf"] = system.ekf
        if fused:
            out.append(simulate(system))
        else:
            monkeypatch.setattr(fused_mod, "fusable", lambda ctrl, ekf: False)
            out.append(simulate(system))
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


def test_wrapped_phases_are_called(monkeypatch):
    """A replaced EKF.predict or MPC.step (on the class or on the instance) disables the fused
    step, so the wrapper runs."""
    from auvsim.estimation.ekf import EKF
    from auvsim.mpc.linear import MPC

    system = build(scenario("ltv-sdw"))
    ctrl, ekf = system.controller, system.ekf
    assert fused_mod.fusable(ctrl, ekf)
    real_predict, real_step = EKF.predict, MPC.step
    for cls, name, wrapper in ((EKF, "predict", lambda self, beta: real_predict(self, beta)),
                               (MPC, "step", lambda self, x: real_step(self, x))):
        monkeypatch.setattr(cls, name, wrapper)
        assert not fused_mod.fusable(ctrl, ekf), name
        monkeypatch.undo()
    ctrl.step = lambda x: real_step(ctrl, x)  # a wrapper on the instance (as benchmarks/peers.py times peers)
    assert not fused_mod.fusable(ctrl, ekf)
    del ctrl.step
    assert fused_mod.fusable(ctrl, ekf)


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
