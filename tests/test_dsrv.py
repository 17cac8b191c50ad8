"""The NPS DSRV, the second built-in vehicle model (``vehicle: {model: dsrv}``): its published
open-loop behaviour against an independent integration written here, the composed model's
automatic Jacobians against finite differences, the composed machinery against the compiled
default vehicle, and every controller on it."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp

from auvsim.vehicle import VEHICLES
from auvsim.vehicle.dynamics import Dynamics

# the scenario, shipped (scenarios/dsrv/step_response.yaml); its body is the text
STEP = (Path(__file__).resolve().parent.parent / "scenarios" / "dsrv" / "step_response.yaml").read_text()

# the published model (Fossen's DSRV.py, Healey 1992), transcribed here from the text
U0, T_DELTA, DELTA_MAX = 4.11, 1.0, math.radians(20.0)
IY, M, MQDOT, ZQDOT, MWDOT, ZWDOT = 0.001925, 0.036391, -0.001573, -0.000130, -0.000146, -0.031545
MQ, ZQ, MW, ZW, MDELTA, ZDELTA = -0.01131, -0.017455, 0.011175, -0.043938, -0.012797, 0.027695


def published_rhs(t, y, delta_c):
    """(w, q, theta, delta, x, z_down): the source's equations, NED kinematics (z down)."""
    w, q, th, delta, _x, _z = y
    m11, m12, m22, m21 = M - ZWDOT, -ZQDOT, IY - MQDOT, -MWDOT
    det = m11 * m22 - m12 * m21
    U = math.sqrt(U0**2 + w**2)
    Mth = -0.156276 / U**2
    d = max(-DELTA_MAX, min(DELTA_MAX, delta))
    Z = ZQ * q + ZW * w + ZDELTA * d
    Mm = MQ * q + MW * w + Mth * th + MDELTA * d
    return [
        (m22 * Z - m12 * Mm) / det,
        (-m21 * Z + m11 * Mm) / det,
        q,
        (delta_c - d) / T_DELTA,
        U0 * math.cos(th) + w * math.sin(th),
        -U0 * math.sin(th) + w * math.cos(th),
    ]


def published_step_response(t_eval):
    """solve_ivp over each constant-command segment (20 deg to 30 s, 10 deg to 50 s, then 0)."""
    segments = [(0.0, 30.0, 0.3490658504), (30.0, 50.0, 0.1745329252), (50.0, t_eval[-1], 0.0)]
    y = [0.0] * 6
    out = np.full((len(t_eval), 6), np.nan)
    for t0, t1, dc in segments:
        sel = (t_eval >= t0 - 1e-9) & (t_eval <= t1 + 1e-9)
        sol = solve_ivp(
            published_rhs, (t0, t1), y, args=(dc,), t_eval=t_eval[sel], rtol=1e-10, atol=1e-12, method="DOP853"
        )
        out[sel] = sol.y.T
        y = solve_ivp(published_rhs, (t0, t1), y, args=(dc,), rtol=1e-10, atol=1e-12, method="DOP853").y[:, -1]
    return out


@pytest.fixture(scope="module")
def step_run(tmp_path_factory):
    pytest.importorskip("xarray")
    from typer.testing import CliRunner

    import auvsim
    from auvsim.app.cli import app

    d = tmp_path_factory.mktemp("dsrv")
    (d / "step.yaml").write_text(STEP)
    res = CliRunner().invoke(app, ["run", str(d / "step.yaml"), "-o", str(d / "step.h5"), "-q"])
    assert res.exit_code == 0, res.output
    return auvsim.open_run(d / "step.h5")


def test_the_step_response_agrees_with_an_independent_integration(step_run):
    """Every recorded step within 0.5 % of each signal's range (pitch, heave, pitch rate, plane,
    depth) of solve_ivp on the published equations."""
    r = step_run
    t = r["time_s"].values
    assert len(t) == 400 and r.attrs["end_reason"] == "completed"
    ref = published_step_response(t)
    st = r["plant_state"]
    z_up = r["plant_position_m"].sel(position="z").values
    ours = {
        "w": st.sel(state_var="w").values,
        "q": st.sel(state_var="q").values,
        "theta": st.sel(state_var="theta").values,
        "delta": st.sel(state_var="delta").values,
        "depth": z_up[0] - z_up,
    }
    theirs = {"w": ref[:, 0], "q": ref[:, 1], "theta": ref[:, 2], "delta": ref[:, 3], "depth": ref[:, 5]}
    for k in ours:
        span = np.ptp(theirs[k])
        assert span > 0, k
        err = np.max(np.abs(ours[k] - theirs[k])) / span
        assert err <= 5e-3, (k, err)
    # the published behaviour: nose down and diving under the 20 deg plane, level again at the end
    assert theirs["theta"][149] < -0.2 and theirs["depth"][149] > 30
    assert abs(ours["theta"][-1]) < 1e-3 and np.all(st.sel(state_var="u").values == U0)


def _dsrv_dyn(tau_f=20.0):
    spec, _ = VEHICLES["dsrv"].load("default")
    return Dynamics(VEHICLES["dsrv"], spec, {"u": U0}, tau_f, 0.0)


def test_the_automatic_jacobians_match_finite_differences():
    """df/dx and df/du of the composed DSRV (CasADi's AD) against central differences, at states
    off the trim, and the Euler and RK4 steps' Jacobians likewise (rtol 1e-6)."""
    dyn = _dsrv_dyn()
    assert dyn.names == ("u", "w", "q", "theta", "kappa", "x_f", "theta_floor", "delta")
    rng = np.random.default_rng(3)
    n = dyn.nx
    for _ in range(5):
        x = np.array([U0, 0.3, 0.1, 0.2, 5.0, 1e-3, 0.05, 0.1]) * rng.uniform(-1, 1, n)
        x[0] = U0
        u = float(rng.uniform(-0.3, 0.3))
        A, B = dyn.jacobians(x, u)
        eps = 1e-6
        Afd = np.column_stack([(dyn.f(x + eps * e, u) - dyn.f(x - eps * e, u)) / (2 * eps) for e in np.eye(n)])
        Bfd = (dyn.f(x, u + eps) - dyn.f(x, u - eps)) / (2 * eps)
        np.testing.assert_allclose(A, Afd, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(B, Bfd, rtol=1e-6, atol=1e-8)
        Ae, _ = dyn.euler_jacobians(x, u, 0.2)
        np.testing.assert_allclose(Ae, np.eye(n) + 0.2 * A, rtol=1e-12, atol=1e-14)
        xp, Phi = _rk4(dyn, x, u)
        Pfd = np.column_stack(
            [(_rk4(dyn, x + eps * e, u)[0] - _rk4(dyn, x - eps * e, u)[0]) / (2 * eps) for e in np.eye(n)]
        )
        np.testing.assert_allclose(Phi, Pfd, rtol=1e-6, atol=1e-8)


def _rk4(dyn, x, u, h=0.02, n=10):
    """The EKF's RK4 model of the DSRV (its generated ``stage`` kernel): the step and its Jacobian."""
    from auvsim.estimation.rk4 import rk4_step_jac

    nx = dyn.nx
    out, Phi = np.zeros(nx), np.zeros((nx, nx))
    rk4_step_jac(
        dyn.vm,
        np.ascontiguousarray(x, dtype=float),
        u,
        h,
        n,
        out,
        Phi,
        np.zeros((4, nx)),
        np.zeros((4, nx, nx)),
        np.zeros(nx),
        np.zeros((nx, nx)),
        np.zeros((nx, nx)),
    )
    return out, Phi


DSRV_MPC = {"name": "dsrv-mpc", "duration_s": 60, "vehicle": {"model": "dsrv"}, "initial": {"offset_m": 10.0}}


@pytest.mark.parametrize("model", ["lti", "ltv", "nmpc"])
def test_every_controller_brings_the_dsrv_to_the_reference(cli, tmp_path, model):
    import h5py

    if model == "nmpc":
        pytest.importorskip("casadi")
    sc = {**DSRV_MPC, "controller": {"model": model, "weights": {"mode": "state_dependent"}}}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(sc))
    res = cli("run", tmp_path / "s.yaml", "-o", tmp_path / "s.h5", "-q")
    assert res.exit_code == 0, res.stderr
    with h5py.File(tmp_path / "s.h5") as f:
        kappa = f["plant/state"][:, 4]
        beta = f["control/beta_rad"][:]
        assert f.attrs["beta_max_rad"] == pytest.approx(math.radians(20))  # the DSRV's default bound, recorded
    assert abs(kappa[0]) == pytest.approx(10.0) and np.max(np.abs(kappa[-50:])) < 1.0
    assert np.max(np.abs(beta)) <= math.radians(20) + 1e-9  # the DSRV's plane bound is the default input bound
    if model == "lti":  # the report reads a file with the DSRV's eight state columns
        res = cli("report", tmp_path / "s.h5", "-o", tmp_path / "rep", "--format", "md")
        assert res.exit_code == 0, res.stderr
        assert (tmp_path / "rep" / "report.md").is_file() and len(list((tmp_path / "rep").glob("*.png"))) >= 3


@pytest.mark.parametrize(
    "change, key, words",
    [
        ({"vehicle": {"model": "dsrv", "length_scale": 2.0}}, "vehicle: length_scale", "expected 1"),
        ({"initial": {"offset_m": 5.0, "surge_mps": 3.0}}, "initial.surge_mps", "holds the surge constant"),
    ],
)
def test_what_does_not_fit_the_dsrv_is_refused_naming_the_key(cli, tmp_path, change, key, words):
    sc = {**DSRV_MPC, "controller": {"model": "lti", "weights": {"mode": "constant"}}, **change}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(sc))
    res = cli("run", path, "-o", tmp_path / "bad.h5", "-q")
    assert res.exit_code == 2
    assert key in res.stderr and words in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "bad.h5").exists()


def test_a_bad_dsrv_parameter_file_names_the_file_and_the_key(cli, tmp_path):
    from auvsim.vehicle.params import default_vehicle_text

    data = yaml.safe_load(default_vehicle_text("dsrv.yaml"))
    data["derivatives"]["Mq"] = "fast"
    data["mass"].pop("Iy")
    (tmp_path / "dsrv_bad.yaml").write_text(yaml.safe_dump(data))
    sc = {
        **DSRV_MPC,
        "controller": {"model": "lti", "weights": {"mode": "constant"}},
        "vehicle": {"model": "dsrv", "file": "dsrv_bad.yaml"},
    }
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(sc))
    res = cli("run", tmp_path / "s.yaml", "-o", tmp_path / "s.h5", "-q")
    assert res.exit_code == 2, res.stderr
    assert "dsrv_bad.yaml: derivatives.Mq" in res.stderr and "dsrv_bad.yaml: mass.Iy: missing" in res.stderr


def test_the_floor_angle_state_is_what_keeps_the_filter_consistent(monkeypatch):
    """The DSRV's restoring moment reads the absolute pitch theta + theta*. On the paper's sloping
    floor (filtered noise) an internal model without theta* as a state sees the restoring moment of
    the wrong pitch: the EKF's NEES leaves its band by orders of magnitude and its gate rejects the
    altimeter; with the state (the default) it is consistent and rejects nothing. On a flat floor
    (theta* = 0) both are consistent, which places the cause in the floor angle."""
    from auvsim.loop.simulate import simulate
    from auvsim.loop.system import build
    from auvsim.results.metrics import nees_figures
    from auvsim.scenario import scenario_from_dict

    base = {
        "name": "fa",
        "duration_s": 150,
        "seed": 2,
        "vehicle": {"model": "dsrv"},
        "initial": {"offset_m": 20.0},
        "seafloor": {"model": "filtered_noise", "tau_s": 20, "sigma_radps": 5.0e-4},
        "controller": {"model": "lti", "weights": {"mode": "constant"}},
    }

    def run(floor_state: bool, floor: dict | None = None):
        with monkeypatch.context() as m:
            if not floor_state:  # the DSRV declared without the floor-angle state
                m.setitem(VEHICLES, "dsrv", dataclasses.replace(VEHICLES["dsrv"], floor_angle=False))
            sc = scenario_from_dict({**base, **({"seafloor": floor} if floor else {})}, "test")
            sys_ = build(sc)
            assert ("theta_floor" in sys_.dyn_model.names) == floor_state
            tr = simulate(sys_)
        gated = float(np.mean((tr.est_flags[1:] & 1) != 0))
        return nees_figures(tr.time_s, tr.nees, tr.nis, 60.0, tr.state.shape[1])["nees_mean_cruise"], gated

    nees_with, gated_with = run(True)
    nees_without, gated_without = run(False)
    assert nees_with < 10 and gated_with == 0.0
    assert nees_without > 100 and gated_without > 0.2
    flat = {"model": "flat"}
    assert run(False, flat)[0] < 10 and run(True, flat)[0] < 10


def test_the_dsrv_stays_where_its_linearisation_holds():
    """Why the paper's fig. 3 claim (LTI fails from 50 m) fails on the DSRV (docs/reproduction.md):
    LTI converges from 100 m because the 20 deg plane caps the pitch at 0.244 rad, where
    sin(theta) is theta to 1 %: the model linearised at the origin stays right."""
    from auvsim.loop.simulate import simulate
    from auvsim.loop.system import build
    from auvsim.results.metrics import MetricSpec, summarise_trajectory
    from auvsim.scenario import load_with_origin

    sc = load_with_origin(Path(__file__).resolve().parent.parent / "scenarios" / "dsrv" / "fig3_lti_const_50m.yaml")
    sc = sc.variant({"initial.offset_m": 100.0, "duration_s": 160.0})
    tr = simulate(build(sc))
    s = summarise_trajectory(tr, MetricSpec.from_scenario(sc))
    assert s["verdict"] == "converged", s["verdict"]
    th = tr.state[:, 3]
    assert np.max(np.abs(th)) <= 0.245
    big = np.abs(th) > 1e-3
    assert np.all(np.abs(np.sin(th[big]) - th[big]) <= 0.01 * np.abs(th[big]))


def test_validate_knows_a_dsrv_parameter_file(cli, tmp_path):
    """``auvsim validate`` tells a DSRV parameter file by its keys and checks it with the model's loader."""
    from auvsim.vehicle.params import default_vehicle_text

    good = tmp_path / "dsrv.yaml"
    good.write_text(default_vehicle_text("dsrv.yaml"))
    res = cli("validate", good)
    assert res.exit_code == 0 and "valid vehicle file" in res.stdout, res.stderr
    data = yaml.safe_load(good.read_text())
    data["mass"]["m"] = -1.0
    data["derivatives"]["Mbogus"] = 1.0
    bad = tmp_path / "dsrv_bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    res = cli("validate", bad)
    assert res.exit_code == 2
    assert f"{bad}: mass.m: Input should be greater than 0" in res.stderr
    assert f"{bad}: derivatives.Mbogus: unknown key" in res.stderr
