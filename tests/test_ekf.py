"""Tests of auvsim/ekf.py: exactness on a linear plant, convergence and consistency on the vehicle."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from auvsim.estimation.ekf import EKF
from auvsim.vehicle import IK, ITH, NX, load_vehicle, trim_propeller, trim_state
from auvsim.vehicle.default import dynamics as remus

NZ = NX + 3  # the plant state: the vehicle's six, X, Z, theta* (auvsim.world.plant)


# -- linear plant: the EKF is the Kalman filter -----------------------------------------------
def _random_linear_system(n, ny, seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    A *= 0.9 / max(abs(np.linalg.eigvals(A)))  # stable, spectral radius 0.9
    B = rng.normal(size=n)
    H = rng.normal(size=(ny, n))
    L = rng.normal(size=(n, n)) * 0.1
    Qn = L @ L.T + 1e-3 * np.eye(n)
    M = rng.normal(size=(ny, ny)) * 0.2
    R = M @ M.T + 0.05 * np.eye(ny)
    return rng, A, B, H, Qn, R


class TextbookKF:
    """Standard-form linear Kalman filter: predict, then update with P = (I - K H) P."""

    def __init__(self, A, B, H, R, Q, x0, P0):
        self.A, self.B, self.H, self.R, self.Q = A, B, H, R, Q
        self.x, self.P = x0.copy(), P0.copy()

    def predict(self, u):
        self.x = self.A @ self.x + self.B * u
        self.P = self.A @ self.P @ self.A.T + self.Q

    def update(self, y):
        S = self.H @ self.P @ self.H.T + self.R
        K = self.P @ self.H.T @ np.linalg.inv(S)
        self.x = self.x + K @ (y - self.H @ self.x)
        self.P = (np.eye(len(self.x)) - K @ self.H) @ self.P


def _linear_model(A, B):
    """``step`` and ``jac`` callables of the linear model x+ = A x + B u, in the EKF's interface."""

    def step(x, u, out):
        out[:] = A @ x + B * u
        return out

    def jac(x, u, Aout, Bout):
        Aout[:] = A
        Bout[:] = B
        return Aout, Bout

    return step, jac


@pytest.mark.parametrize("n,ny,seed", [(3, 1, 1), (4, 2, 2)])
def test_ekf_equals_linear_kalman_filter(n, ny, seed):
    rng, A, B, H, Qn, R = _random_linear_system(n, ny, seed)
    x0 = rng.normal(size=n)
    P0 = np.diag(rng.uniform(0.5, 2.0, size=n))
    x0_in, P0_in = x0.copy(), P0.copy()

    step, jac = _linear_model(A, B)
    ekf = EKF(step, jac, H, R, Qn, x0, P0)
    kf = TextbookKF(A, B, H, R, Qn, x0, P0)
    LQ, LR = np.linalg.cholesky(Qn), np.linalg.cholesky(R)
    xt = x0 + np.linalg.cholesky(P0) @ rng.normal(size=n)
    for k in range(200):
        u = math.sin(0.1 * k) + 0.3 * rng.normal()
        xt = A @ xt + B * u + LQ @ rng.normal(size=n)
        y = H @ xt + LR @ rng.normal(size=ny)
        ekf.predict(u)
        kf.predict(u)
        np.testing.assert_allclose(ekf.x, kf.x, rtol=0, atol=1e-9, err_msg=f"predict x, step {k}")
        np.testing.assert_allclose(ekf.cov, kf.P, rtol=0, atol=1e-9, err_msg=f"predict P, step {k}")
        xpred = kf.x.copy()
        ekf.update(y)
        kf.update(y)
        np.testing.assert_allclose(ekf.x, kf.x, rtol=0, atol=1e-9, err_msg=f"update x, step {k}")
        np.testing.assert_allclose(ekf.cov, kf.P, rtol=0, atol=1e-9, err_msg=f"update P, step {k}")
        np.testing.assert_allclose(ekf.innovation, y - H @ xpred, rtol=0, atol=1e-9)
        assert np.array_equal(ekf.cov, ekf.cov.T)
    # the filter does something: the covariance left its initial value, and the inputs are not mutated
    assert np.max(np.abs(ekf.cov - P0)) > 1e-2
    np.testing.assert_array_equal(x0, x0_in)
    np.testing.assert_array_equal(P0, P0_in)


def test_ekf_innovation_is_measurement_minus_prediction():
    rng, A, B, H, Qn, R = _random_linear_system(3, 2, 7)

    step, jac = _linear_model(A, B)
    ekf = EKF(step, jac, H, R, Qn, np.zeros(3), np.eye(3))
    ekf.predict(0.7)
    xpred = ekf.x.copy()
    y = np.array([0.3, -1.2])
    ekf.update(y)
    np.testing.assert_allclose(ekf.innovation, y - H @ xpred, atol=1e-14)
    np.testing.assert_allclose(xpred, B * 0.7, atol=1e-14)


# -- vehicle model, altitude only ------------------------------------------------------------
H_DT = 0.2
QN_STD = np.array([1e-3, 1e-3, 1e-3, 1e-4, 1e-3, 1e-6])  # the loop's default process noise
R_STD = 0.05  # default altitude sensor
P0_STD = np.array([0.1, 0.1, 0.05, 0.2, 0.05, 1e-3])


@pytest.fixture(scope="module")
def vehicle_run():
    """Truth: the same Euler model with Gaussian process noise Qn and altitude noise R (so the
    filter's noise model is exactly right); a slow rudder sinusoid for excitation. The estimate
    starts 0.15 rad off in pitch. Fixed seed."""
    p, _ = load_vehicle("default")
    d = remus(p, trim_propeller(p, 1.5), tau_f=20.0)
    Qn = np.diag(QN_STD**2)
    R = np.array([[R_STD**2]])
    H = np.zeros((1, NX))
    H[0, IK] = 1.0
    x0 = trim_state(1.5)
    xe0 = x0.copy()
    xe0[ITH] = 0.15
    ekf = EKF(
        lambda x, b, out: d.euler_step(x, b, H_DT, out),
        lambda x, b, A, B: d.euler_jacobians(x, b, H_DT, A, B),
        H,
        R,
        Qn,
        xe0,
        np.diag(P0_STD**2),
    )
    rng = np.random.default_rng(12345)
    LQ = np.diag(QN_STD)
    n = 2500  # 500 s
    xt = x0.copy()
    err = np.zeros((n, NX))
    nees = np.zeros(n)
    sd = np.zeros((n, NX))
    for k in range(n):
        b = 0.05 * math.sin(2 * math.pi * k * H_DT / 30.0)
        xt = d.euler_step(xt, b, H_DT) + LQ @ rng.standard_normal(NX)
        y = H @ xt + R_STD * rng.standard_normal(1)
        ekf.predict(b)
        ekf.update(y)
        e = xt - ekf.x
        err[k] = e
        nees[k] = e @ np.linalg.solve(ekf.cov, e)
        sd[k] = np.sqrt(np.diagonal(ekf.cov))
    return err, nees, sd


def test_vehicle_ekf_pitch_and_altitude_converge(vehicle_run):
    err, _, sd = vehicle_run
    assert np.max(np.abs(err[:10, ITH])) > 0.05  # it did start wrong (0.15 rad before the first update)
    last = slice(-500, None)
    # theta within 0.02 rad and kappa within 0.1 m over the last 100 s
    assert np.max(np.abs(err[last, ITH])) < 0.02
    assert np.max(np.abs(err[last, IK])) < 0.1
    # already converged after 50 s
    assert np.max(np.abs(err[250:, ITH])) < 0.03
    # the pitch uncertainty shrank from 0.2 rad to a few mrad
    assert sd[-1, ITH] < 0.01
    assert sd[-1, IK] < R_STD


def test_vehicle_ekf_nees_consistent(vehicle_run):
    """Mean NEES over the last 500 steps: chi-square with 6 dof has mean 6; samples are
    correlated in time, so the band is generous: [3.5, 9] (a filter that is over- or
    under-confident by a factor of ~1.5 in variance fails)."""
    _, nees, _ = vehicle_run
    m = float(np.mean(nees[-500:]))
    assert 3.5 < m < 9.0, m
    assert float(np.mean(nees[100:])) < 9.0


# -- the RK4 filter and its consistency against the real plant --------------------------------------
def test_rk4_step_jacobian_matches_finite_differences():
    from auvsim.estimation.rk4 import rk4_step_jac
    from auvsim.vehicle import load_vehicle, trim_propeller

    p, _ = load_vehicle("default")
    vm = remus(p, trim_propeller(p, 1.5), 20.0, 0.0).vm

    def step(x):
        out, Phi = np.zeros(6), np.zeros((6, 6))
        rk4_step_jac(
            vm,
            x,
            0.2,
            0.02,
            10,
            out,
            Phi,
            np.zeros((4, 6)),
            np.zeros((4, 6, 6)),
            np.zeros(6),
            np.zeros((6, 6)),
            np.zeros((6, 6)),
        )
        return out, Phi

    x = np.array([1.4, 0.12, -0.2, 0.3, 7.0, 2e-4])
    out, Phi = step(x)
    fd = np.zeros((6, 6))
    for j in range(6):
        h = 1e-6 * max(1.0, abs(x[j]))
        e = np.zeros(6)
        e[j] = h
        fd[:, j] = (step(x + e)[0] - step(x - e)[0]) / (2 * h)
    np.testing.assert_allclose(Phi, fd, rtol=0, atol=1e-6 * max(1.0, np.max(np.abs(fd))))
    # and the state is the plant's RK4 of the same model
    from auvsim.seafloor import FlatFloor
    from auvsim.world.plant import Plant

    z = np.zeros(NZ)
    z[:6] = x
    Plant(remus(p, trim_propeller(p, 1.5), 20.0, 0.0), FlatFloor(), 0.2, 10).step(z, 0.2, 0.0)
    np.testing.assert_allclose(out[:5], z[:5], rtol=0, atol=1e-12)


def _fig6_nees(disc: str, seeds: int, duration_s: float):
    """Per-step NEES averaged over Monte Carlo seeds of fig. 6 (the real plant: RK4, floor and
    sensor noise), with the initial estimate drawn from the initial covariance."""
    import yaml as _yaml

    from auvsim.loop.simulate import simulate
    from auvsim.loop.system import build
    from auvsim.scenario import scenario_from_dict

    base = _yaml.safe_load((Path(__file__).resolve().parents[1] / "scenarios/paper/fig6_ltv_sdw_50m.yaml").read_text())
    base["duration_s"] = duration_s
    runs = []
    for s in range(seeds):
        d = dict(base, seed=300 + s, estimator={"kind": "ekf", "discretisation": disc, "initial_estimate": "sampled"})
        tr = simulate(build(scenario_from_dict(d, "fig6")))
        e = tr.estimate - tr.state
        runs.append(np.stack([tr.nees, *(e[:, i] ** 2 / tr.covariance_diag[:, i] for i in range(6))]))
    return tr.time_s, np.nanmean(np.array(runs), axis=0)


def test_rk4_filter_is_consistent_on_the_real_plant_and_euler_is_not():
    """fig. 6, 8 seeds, 100 s. The states that carry noise (theta, kappa, x_f; the plant has no
    noise in u, w, q, whose errors decay with the vehicle's own dynamics to far below any
    covariance floor: see docs/reproduction.md) must have normalised errors inside the 95 %
    band of an 8-seed average in the transient and in cruise; the paper's Euler filter is
    far outside it in the transient (model error during the manoeuvre)."""
    from scipy.stats import chi2

    n = 8
    lo, hi = chi2.ppf([0.025, 0.975], 3 * n) / n  # the 3 noisy states, average of n seeds
    t, r = _fig6_nees("rk4", n, 100.0)
    noisy = r[4] + r[5] + r[6]  # theta, kappa, x_f
    for sel, name in ((t < 60, "transient"), (t >= 60, "cruise")):
        m = float(np.nanmean(noisy[sel]))
        assert lo <= m <= hi, (
            f"rk4 {name}: mean normalised error of theta, kappa, x_f {m:.2f} not in [{lo:.2f}, {hi:.2f}]"
        )
    t, r = _fig6_nees("euler", n, 60.0)
    assert np.nanmean(r[0]) > 100 * chi2.ppf(0.975, 6 * n) / n  # the 6-state NEES of the Euler filter


def test_chi2_quantiles_equal_scipy_stats_bit_for_bit(tmp_path, monkeypatch):
    """auvsim.core.chi2 stands in for scipy.stats.chi2.ppf (the gate, the NEES bands): same bits and
    types, computed (and recorded) the first time, then read from the record in a process that has
    not asked (SciPy's function made to fail), then from the process's own answers (no record left)."""
    import scipy.special
    from scipy.stats import chi2

    from auvsim.core import chi2 as auvsim_chi2

    monkeypatch.setenv("AUVSIM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(auvsim_chi2, "_KNOWN", {})
    records = tmp_path / "cache" / "quantiles"
    asked = [
        (q, df) for q in (0.025, 0.5, 0.975, 0.99, 0.9999, [0.025, 0.975]) for df in (1, 2, 3, 5, 6, 12, 60, 600, 2.5)
    ]

    wants = [chi2.ppf(q, df) for q, df in asked]  # before SciPy's function is made to fail below

    def check():
        for (q, df), want in zip(asked, wants):
            got = auvsim_chi2.chi2_ppf(q, df)
            assert type(got) is type(want) and np.shape(got) == np.shape(want), (q, df)
            assert np.asarray(got).tobytes() == np.asarray(want).tobytes(), (q, df)

    check()  # computed
    assert len(list(records.glob("*.json"))) == 6 * 9 == len(list(records.glob("*.json.sha256")))

    def refused(*args):
        raise AssertionError("computed again")

    monkeypatch.setattr(scipy.special, "gammaincinv", refused)
    known = auvsim_chi2._KNOWN.copy()
    auvsim_chi2._KNOWN.clear()
    check()  # from the records
    assert auvsim_chi2._KNOWN.keys() == known.keys()
    for f in records.iterdir():
        f.unlink()
    check()  # from this process's answers
    assert not any(records.iterdir())


@pytest.mark.parametrize("damage", ["bytes", "another key", "not json"])
def test_a_damaged_quantile_record_is_computed_again_with_one_line(tmp_path, monkeypatch, capsys, damage):
    import json

    from auvsim.core import chi2, kernelcache

    monkeypatch.setenv("AUVSIM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(chi2, "_KNOWN", {})
    want = chi2.chi2_ppf([0.025, 0.975], 7)
    chi2._KNOWN.clear()  # the next answer from the record, as in a new process
    (record,) = (tmp_path / "cache" / "quantiles").glob("*.json")
    if damage == "bytes":
        data = record.read_bytes()
        record.write_bytes(data[:30] + b"\xff" * 4 + data[34:])
    else:  # with a digest that holds: what another writer (or a copy) put under this name
        rec = json.loads(record.read_text())
        text = b"{" if damage == "not json" else json.dumps(dict(rec, key="0" * 32)).encode()
        kernelcache.write_with_digest(record, text)
    capsys.readouterr()
    got = chi2.chi2_ppf([0.025, 0.975], 7)
    err = capsys.readouterr().err.strip().splitlines()
    assert got.tobytes() == want.tobytes()
    assert len(err) == 1 and str(record) in err[0] and chi2.AGAIN in err[0], err
    assert kernelcache.mismatch(record, record.read_bytes()) is None  # written again, whole
    assert json.loads(record.read_text())["key"] == record.stem


def test_a_gate_probability_whose_threshold_underflows_is_refused():
    """1e-300 made the chi-square threshold 0, read as "no gate": nothing was rejected. Below the
    smallest probability whose threshold is a normal double for one sensor it is refused, naming
    the key and the range; at that bound the gate exists (and rejects every reading)."""
    import sys

    from auvsim.core.chi2 import chi2_ppf
    from auvsim.core.errors import ScenarioError
    from auvsim.estimation.spec import GATE_PROBABILITY_MIN
    from auvsim.scenario import scenario_from_dict

    assert chi2_ppf(GATE_PROBABILITY_MIN, 1) >= 0.999 * sys.float_info.min
    assert chi2_ppf(GATE_PROBABILITY_MIN / 10, 1) < sys.float_info.min  # below it: not a normal number
    base = {"name": "g", "initial": {"offset_m": 0.0}, "controller": {"model": "lti", "weights": {"mode": "constant"}}}
    for p in (1e-300, 1e-160):
        with pytest.raises(ScenarioError) as exc:
            scenario_from_dict({**base, "estimator": {"gate_probability": p}}, "s.yaml")
        msg = "\n".join(exc.value.problems)
        assert "s.yaml: estimator.gate_probability:" in msg and "underflows" in msg and "null for no gate" in msg
    from auvsim.loop.system import build

    sc = scenario_from_dict({**base, "estimator": {"gate_probability": 2 * GATE_PROBABILITY_MIN}}, "s.yaml")
    assert build(sc).ekf.gate > 0.0
