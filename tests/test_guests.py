"""Issue 34, item 5: plug-ins are guests. Every call into a plug-in (controller, estimator, sea
floor, QP backend, vehicle) is guarded: an exception or a wrong return names the plug-in, its
module, the call and the step (one line; in a sweep, each case's failure); a broken contract at
load is exit 2 before the run; a plug-in cannot write into another part's arrays.

The misbehaving plug-ins are one module, written into the test's folder (``auvsim_bad``),
registered in this process by importing it, and in a sweep's workers through their preload list.
"""

from __future__ import annotations

import importlib
import subprocess
import sys

import h5py
import numpy as np
import pytest
from test_robustness import env
from typer.testing import CliRunner

from auvsim import estimation, mpc, seafloor
from auvsim.app.cli import app
from auvsim.core import guest, registry
from auvsim.mpc import backends
from auvsim.vehicle import VEHICLES

BAD = '''
"""Plug-ins that misbehave, one of each kind per way."""
import math
from typing import Literal

import numpy as np
import yaml

from auvsim import estimation, mpc, seafloor
from auvsim.core.specs import Spec
from auvsim.estimation.spec import EstimatorSpecBase
from auvsim.mpc import ControllerSpecBase, Status, StepInfo
from auvsim.mpc.backends import register as register_qp
from auvsim.mpc.qp import QPArrays
from auvsim.seafloor.spec import SeaFloorSpec
from auvsim.vehicle import IK, Quantity, VehicleModel, register as register_vehicle

CONTROLLERS = ("bad_div", "bad_beta", "bad_write", "bad_none")


def _spec(name):
    return type(f"Spec_{name}", (ControllerSpecBase,), {"__annotations__": {"model": Literal[name]}})


class Law:
    """beta = 0.02 kappa_hat; then each misbehaves its own way."""

    def __init__(self, spec, ctx):
        self.kind, self.calls = spec.model, 0
        self.info, self.phase_s = StepInfo(), np.zeros(3)
        self.u_prev = 0.0

    def step(self, x_hat):
        k, self.calls = self.calls, self.calls + 1
        if self.kind == "bad_div" and k == 50:
            return 1 / 0
        if self.kind == "bad_write" and k == 3:
            x_hat[:] = 1e9
        self.info.beta = float(np.clip(0.02 * x_hat[IK], -0.3, 0.3))
        if self.kind == "bad_beta" and k == 7:
            self.info.beta = "left"
        self.info.status, self.info.weight = 1, 0.0
        return self.info


for _name in CONTROLLERS[:3]:
    mpc.register(_name, _spec(_name), Law)
mpc.register("bad_none", _spec("bad_none"), lambda spec, ctx: object())


class FlagsSpec(EstimatorSpecBase):
    kind: Literal["bad_flags"]


class YSpec(EstimatorSpecBase):
    kind: Literal["bad_y"]


class Observer:
    def __init__(self, spec, ctx):
        self.kind = spec.kind
        self.x = np.array(ctx.x_trim, dtype=float)
        self.cov = np.eye(self.x.size)
        self.nis = np.full(1, math.nan)

    def step_flags(self, beta, y):
        if self.kind == "bad_y":
            y[0] = 0.0
        return "ok" if self.kind == "bad_flags" else 0

    def nees(self, x_true):
        return 0.0


estimation.register("bad_flags", FlagsSpec, Observer)
estimation.register("bad_y", YSpec, Observer)


class FloorSpec(SeaFloorSpec):
    model: Literal["bad_floor"]


seafloor.register("bad_floor", FloorSpec, lambda spec, base_dir: object())


class RaisingQP(QPArrays):
    def __init__(self, nz, m, max_iter, eps_abs, eps_rel):
        super().__init__(nz, m)

    def solve(self, update_H=True, update_G=True, update_bounds=True):
        raise RuntimeError("the factorisation failed")


class StatusQP(RaisingQP):
    def solve(self, update_H=True, update_G=True, update_bounds=True):
        return 99


register_qp("bad_raise", lambda: RaisingQP)
register_qp("bad_status", lambda: StatusQP)


class GliderSpec(Spec):
    name: str = "glider"


def _load(file, base_dir=None):
    return GliderSpec(), "name: glider\\n"


def _zeta(m, p, s, u):
    return {"w": -s["w"] + 0.5 * u, "q": -s["q"] - 0.4 * s["theta"] - 0.6 * u, "zeta": 0.0}


def _list(m, p, s, u):
    return [-s["w"] + 0.5 * u, -s["q"] - 0.6 * u]


def _broken_load(file, base_dir=None):
    raise KeyError("mass")


def _good(m, p, s, u):
    return {"w": -s["w"] + 0.5 * u, "q": -s["q"] - 0.4 * s["theta"] - 0.6 * u}


def _broken_trim(p, cruise_speed_mps, surge_rate):
    raise LookupError("no trim table")


for _name, _rates, _load_fn, _trim in (("bad_zeta", _zeta, _load, None), ("bad_list", _list, _load, None),
                                       ("bad_load", _zeta, _broken_load, None),
                                       ("bad_trim", _good, _load, _broken_trim)):
    register_vehicle(VehicleModel(
        name=_name, title="a glider that breaks its contract",
        states=(Quantity("w", "m/s", "heave"), Quantity("q", "rad/s", "pitch rate")),
        inputs=(Quantity("plane", "rad", "plane"),), load=_load_fn, sources=("tests",), rates=_rates,
        input_bound=0.3, cruise_speed_mps=1.0, trim=_trim))
'''

NAMES = {
    "controller": (mpc.CONTROLLERS, ("bad_div", "bad_beta", "bad_write", "bad_none")),
    "estimator": (estimation.ESTIMATORS, ("bad_flags", "bad_y")),
    "seafloor": (seafloor.FLOORS, ("bad_floor",)),
    "qp": (backends.QP_BACKENDS, ("bad_raise", "bad_status")),
    "vehicle": (VEHICLES, ("bad_zeta", "bad_list", "bad_load", "bad_trim")),
}

SCENARIO = """name: guest
duration_s: 20
dt_s: 0.2
seed: 4
initial: {offset_m: 8}
seafloor: {model: flat}
estimator: {kind: truth}
controller: {model: bad_div, beta_max_rad: 0.3}
"""


@pytest.fixture
def bad(tmp_path, monkeypatch):
    (tmp_path / "auvsim_bad.py").write_text(BAD, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("auvsim_bad", None)
    importlib.import_module("auvsim_bad")
    yield tmp_path
    for table, names in NAMES.values():
        for n in names:
            table.pop(n, None)
    sys.modules.pop("auvsim_bad", None)
    registry.changed()


def run(tmp_path, text: str, *extra):
    scen = tmp_path / "g.yaml"
    scen.write_text(text)
    res = CliRunner().invoke(app, ["run", str(scen), "-o", str(tmp_path / "g.h5"), "-q", *extra])
    return res, scen


def one_line(res, code: int, *words) -> str:
    out = res.output
    assert res.exit_code == code, out
    assert "Traceback" not in out and "internal error" not in out, out
    lines = [ln for ln in out.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, out
    for w in words:
        assert w in out, (w, out)
    return out


def test_a_controller_that_raises_is_named_with_its_step_and_time(bad):
    res, _ = run(bad, SCENARIO)
    one_line(
        res,
        1,
        "controller plug-in 'bad_div' (module auvsim_bad)",
        "step(x_hat)",
        "at step 50 (t = 10 s)",
        "ZeroDivisionError: division by zero",
    )
    assert not (bad / "g.h5").exists()


def test_a_controller_that_returns_a_string_beta_is_named(bad):
    res, _ = run(bad, SCENARIO.replace("bad_div", "bad_beta"))
    one_line(
        res,
        1,
        "controller plug-in 'bad_beta' (module auvsim_bad)",
        "at step 7 (t = 1.4 s)",
        "returned beta = 'left' (a str); expected a real number",
    )


@pytest.mark.parametrize("estimator", ["truth", "ekf"])
def test_a_controller_cannot_write_into_the_estimate(bad, estimator):
    """The controller is given a read-only view of the estimate (the EKF's, or the true state's):
    its write is an error naming it, and reaches neither the filter nor the plant."""
    res, _ = run(bad, SCENARIO.replace("bad_div", "bad_write").replace("kind: truth", f"kind: {estimator}"))
    one_line(
        res,
        1,
        "controller plug-in 'bad_write' (module auvsim_bad)",
        "at step 3 (t = 0.6 s)",
        "wrote into an array it is given read-only",
    )


def test_a_controller_without_prediction_runs_with_predictions_asked_for(bad):
    """``output.predictions`` asks a controller for its plan only where it has one: the guard
    does not make a guest seem to have methods it lacks."""
    res, _ = run(
        bad,
        SCENARIO.replace("bad_div", "bad_beta").replace("duration_s: 20", "duration_s: 1")
        + "output: {predictions: true}\n",
    )
    assert res.exit_code == 0, res.output


def test_a_controller_without_step_is_exit_2_before_the_run(bad):
    res, scen = run(bad, SCENARIO.replace("bad_div", "bad_none"))
    one_line(
        res,
        2,
        f"{scen}: controller.model: controller plug-in 'bad_none' (module auvsim_bad)",
        "object has no method step(x_hat)",
    )


def test_an_estimator_that_returns_a_string_is_named(bad):
    res, _ = run(bad, SCENARIO.replace("kind: truth", "kind: bad_flags"))
    one_line(
        res,
        1,
        "estimator plug-in 'bad_flags' (module auvsim_bad)",
        "step_flags(beta, y) at step 1",
        "returned 'ok' (a str); expected the step's flags, an integer",
    )


def test_an_estimator_cannot_write_into_the_measurement(bad):
    res, _ = run(bad, SCENARIO.replace("kind: truth", "kind: bad_y"))
    one_line(
        res,
        1,
        "estimator plug-in 'bad_y' (module auvsim_bad)",
        "step_flags(beta, y) at step 1",
        "wrote into an array it is given read-only",
    )


def test_a_floor_that_is_not_a_seafloor_is_exit_2(bad):
    res, scen = run(bad, SCENARIO.replace("model: flat", "model: bad_floor"))
    one_line(
        res,
        2,
        f"{scen}: seafloor.model: seafloor plug-in 'bad_floor' (module auvsim_bad)",
        "build(spec, base_dir): built a object; expected a subclass of auvsim.seafloor.base.SeaFloor",
    )


PAPER_LTI = """name: guest-qp
duration_s: 10
seed: 2
initial: {offset_m: 20}
seafloor: {model: flat}
controller: {model: lti, weights: {mode: constant}, qp_solver: QP}
"""


@pytest.mark.parametrize(
    "backend,words",
    [
        ("bad_raise", "raised RuntimeError: the factorisation failed"),
        ("bad_status", "returned 99 (a int); expected a status of auvsim.mpc.Status"),
    ],
)
def test_a_qp_backend_that_fails_is_named(bad, backend, words):
    res, _ = run(bad, PAPER_LTI.replace("QP", backend))
    one_line(
        res,
        1,
        f"QP backend plug-in '{backend}' (module auvsim_bad)",
        "solve(update_H, update_G, update_bounds)",
        "at step 0 (t = 0 s)",
        words,
    )


VEHICLE = """name: guest-vehicle
duration_s: 10
vehicle: {model: MODEL}
initial: {offset_m: 2.0}
controller: {model: ltv, weights: {mode: constant}}
"""


@pytest.mark.parametrize(
    "model,words",
    [
        ("bad_zeta", "returned the key(s) 'zeta', not among its declared states (w, q)"),
        ("bad_list", "returned a list; expected a mapping of each of its states (w, q) to its derivative"),
        ("bad_load", "vehicle: vehicle model 'bad_load': its load raised KeyError"),
        (
            "bad_trim",
            "vehicle.model: vehicle plug-in 'bad_trim' (module auvsim_bad): "
            "trim(p, cruise_speed_mps, surge_rate): raised LookupError: no trim table",
        ),
    ],
)
def test_a_vehicle_that_breaks_its_contract_is_exit_2(bad, model, words):
    res, scen = run(bad, VEHICLE.replace("MODEL", model))
    out = one_line(res, 2, str(scen), f"'{model}'", "auvsim_bad", words)
    assert "rates(m, p, s, u)" in out or model in ("bad_load", "bad_trim")


# the sweep, its workers and the plug-ins: the workers import auvsim_bad (its register lines) first
SWEEP = """
import sys, os
sys.path.insert(0, os.getcwd())
import auvsim_bad
import auvsim.app.sweep.executors as ex
ex.WORKER_PRELOAD.insert(0, "auvsim_bad")
from auvsim.app.cli import main
sys.argv = ["auvsim"] + sys.argv[1:]
main()
"""


def test_a_sweep_records_each_case_failed_by_a_controller_with_the_reason(bad):
    (bad / "s.yaml").write_text(SCENARIO)
    e = env()
    e["PYTHONPATH"] = str(bad) + ":" + e["PYTHONPATH"]
    res = subprocess.run(
        [sys.executable, "-c", SWEEP, "sweep", "s.yaml", "--offsets", "2:8:2", "--workers", "2", "-o", "o.h5", "-q"],
        cwd=bad,
        env=e,
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    with h5py.File(bad / "o.h5", "r") as f:
        assert f.attrs["complete"]
        t = f["cases"][:]
    assert len(t) == 4
    for r in t:
        assert r["verdict"] == b"error"
        assert r["error"].decode() == (
            "controller plug-in 'bad_div' (module auvsim_bad): step(x_hat) at step 50 "
            "(t = 10 s): raised ZeroDivisionError: division by zero"
        )


def test_the_guards_cost_auvsim_s_own_parts_nothing():
    """auvsim's own parts are not guests: nothing of theirs is wrapped."""
    from auvsim.estimation import _ekf
    from auvsim.mpc import _linear
    from auvsim.vehicle.models import params

    assert not any(guest.is_guest(f) for f in (_linear, _ekf, params.load_vehicle))
    assert guest.is_guest(np.clip)  # a function of another package is


def test_read_only_views_follow_their_owner():
    a = np.zeros(3)
    v = guest.read_only(a)
    a[1] = 2.0
    assert v[1] == 2.0
    with pytest.raises(ValueError, match="read-only"):
        v[0] = 1.0
