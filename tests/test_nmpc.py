"""The NMPC baseline (CasADi + IPOPT): its model, its solution against the linear MPC, its
status handling, and the CLI; skipped when CasADi is not installed."""

from __future__ import annotations

import numpy as np
import pytest

from auvsim.loop.system import build
from auvsim.scenario import scenario_from_dict
from auvsim.vehicle import IK, NX

ca = pytest.importorskip("casadi")

from auvsim.mpc.nmpc import NMPC  # noqa: E402


def scen(model="nmpc", N=15, **ctrl):
    c = {"model": model, "horizon_steps": N, "weights": {"mode": "constant"}}
    c.update(ctrl)
    return scenario_from_dict(
        {
            "name": "n",
            "initial": {"offset_m": 0.0},
            "seafloor": {"model": "flat"},
            "estimator": {"kind": "truth"},
            "controller": c,
        },
        "test",
    )


def test_symbolic_model_equals_the_compiled_kernel():
    """NMPC's model (the composition on CasADi symbols with the vehicle's numbers) against the
    generated kernels (the same composition with the parameters as symbols, compiled)."""
    system = build(scen())
    dyn = system.dyn_model
    x = ca.SX.sym("x", NX)
    b = ca.SX.sym("b")
    f = ca.Function("f", [x, b], [dyn.casadi_f(ca, x, b)])
    rng = np.random.default_rng(1)
    for _ in range(30):
        xv = np.array(
            [
                rng.uniform(0.5, 3),
                rng.uniform(-1, 1),
                rng.uniform(-1.5, 1.5),
                rng.uniform(-1.5, 1.5),
                rng.uniform(-50, 50),
                rng.uniform(-1e-3, 1e-3),
            ]
        )
        bv = rng.uniform(-0.5, 0.5)
        ref = dyn.f(xv, bv)
        np.testing.assert_allclose(np.asarray(f(xv, bv)).ravel(), ref, rtol=1e-12, atol=1e-13)


def test_near_the_origin_nmpc_equals_the_linear_mpc():
    """For a small offset the nonlinear optimum and the LTI (linearised) optimum agree to first order."""
    x = build(scen()).x_trim.copy()
    x[IK] = 0.3
    b_n = build(scen("nmpc")).controller.step(x.copy())
    b_l = build(scen("lti")).controller.step(x.copy())
    assert b_n.status == 1 and b_l.status == 1
    assert b_n.beta == pytest.approx(b_l.beta, rel=2e-2, abs=1e-5)


def test_bounds_warm_start_and_plan():
    system = build(scen(N=20))
    m = system.controller
    assert isinstance(m, NMPC)
    x = system.x_trim.copy()
    x[IK] = 40.0
    first = m.step(x.copy())
    it1 = first.iterations
    assert first.status == 1 and abs(first.beta) <= 0.5 + 1e-9
    assert np.all(np.abs(m.plan) <= 0.5 + 1e-9)
    # the same state again: warm-started from the shifted solution, fewer iterations
    second = m.step(x.copy())
    assert second.status == 1 and second.iterations < it1


def test_status_recorded_and_fallback_on_iteration_limit():
    system = build(scen(N=15, nmpc={"max_iter": 1}))
    m = system.controller
    x = system.x_trim.copy()
    x[IK] = 40.0
    m.plan[:] = np.linspace(0.4, -0.4, 15)
    info = m.step(x)
    assert info.status == -1  # maximum iterations
    np.testing.assert_allclose(m.plan, np.clip(np.append(np.linspace(0.4, -0.4, 15)[1:], 0.0), -0.5, 0.5))
    assert info.beta == m.plan[0]


def test_rate_bound_and_pitch_bound_hold_in_the_nmpc_plan():
    system = build(scen(N=20, beta_rate_max_radps=0.5, state_bounds={"pitch_max_rad": 0.4}))
    m = system.controller
    x = system.x_trim.copy()
    x[IK] = 40.0
    info = m.step(x)
    assert info.status == 1
    steps = np.diff(np.concatenate([[0.0], m.plan]))
    assert np.all(np.abs(steps) <= 0.5 * 0.2 + 1e-7)
    X = m.z0[: NX * 21].reshape(21, NX)
    assert np.all(np.abs(X[1:, 3]) <= 0.4 + info.slack_pitch + 1e-6)


def test_cli_runs_nmpc_and_without_casadi_exits_2(cli, tmp_path, monkeypatch):
    p = tmp_path / "n.yaml"
    p.write_text(
        "name: nm\nduration_s: 2\ninitial: {offset_m: 10}\n"
        "controller: {model: nmpc, horizon_steps: 10, weights: {mode: state_dependent}}\n"
    )
    res = cli("run", p, "-o", tmp_path / "n.h5", "-q")
    assert res.exit_code == 0, res.stderr
    import h5py

    with h5py.File(tmp_path / "n.h5") as f:
        assert np.all(f["solver/status"][:] == 1)
        assert np.all(np.abs(f["control/beta_rad"][:]) <= 0.5 + 1e-9)
    import auvsim.mpc.nmpc as nm

    monkeypatch.setattr(nm, "have_casadi", lambda: False)
    res = cli("run", p, "-o", tmp_path / "m.h5", "-q")
    assert res.exit_code == 2
    assert "controller.model" in res.stderr and "auvsim[nmpc]" in res.stderr
    assert not (tmp_path / "m.h5").exists()
