"""Tests of auvsim/vehicle.py: Jacobians, trim, open-loop figures, step response, file errors.

Reference figures are those of docs/vehicles.md
(REMUS 100 class default vehicle, cruise u0 = 1.5 m/s).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import scipy.linalg as sla
import yaml
from scipy import signal

from auvsim.seafloor import FlatFloor
from auvsim.vehicle import (
    IK,
    IQ,
    ITH,
    IU,
    NX,
    VehicleError,
    default_vehicle_text,
    load_vehicle,
    trim_propeller,
    trim_state,
    vehicle_from_dict,
)
from auvsim.vehicle.default import dynamics as remus
from auvsim.world.plant import Plant

U0 = 1.5

# Finite-difference Jacobian check: central differences with step
# h_j = 1e-6 * max(1, |x_j|) (truncation ~1e-12, round-off ~1e-9 at these scales);
# the analytic Jacobian must agree entrywise to JAC_TOL * max(1, max|J_fd|).
JAC_TOL = 1e-6

NZ = NX + 3  # the plant state: the vehicle's six, X, Z, theta* (auvsim.world.plant)


@pytest.fixture(scope="module")
def default_dict():
    return yaml.safe_load(default_vehicle_text())


@pytest.fixture(scope="module")
def p_odd():
    p, _ = load_vehicle("default")
    assert p.quadratic_lift_odd
    return p


@pytest.fixture(scope="module")
def p_literal(default_dict):
    d = copy.deepcopy(default_dict)
    d["rudder"]["quadratic_lift"] = "literal"
    p = vehicle_from_dict(d, "literal")
    assert not p.quadratic_lift_odd
    return p


@pytest.fixture(scope="module")
def nu0(p_odd):
    return trim_propeller(p_odd, U0)


@pytest.fixture(scope="module")
def dyn(p_odd, nu0):
    return remus(p_odd, nu0, tau_f=20.0)


def _fd_jac(fun, x, beta):
    """Central finite differences of ``fun(x, beta)`` wrt x (6x6) and beta (6)."""
    x = np.asarray(x, float)
    A = np.zeros((NX, NX))
    for j in range(NX):
        h = 1e-6 * max(1.0, abs(x[j]))
        e = np.zeros(NX)
        e[j] = h
        A[:, j] = (fun(x + e, beta) - fun(x - e, beta)) / (2 * h)
    hb = 1e-6 * max(1.0, abs(beta))
    B = (fun(x, beta + hb) - fun(x, beta - hb)) / (2 * hb)
    return A, B


def _random_states(n, seed):
    """States with u in [0.5, 3], wide w, q, theta (incl. |theta| near 1.5), beta of both signs."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        x = np.array(
            [
                rng.uniform(0.5, 3.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.5, 1.5),
                rng.uniform(-1.55, 1.55),
                rng.uniform(-100.0, 100.0),
                rng.uniform(-0.1, 0.1),
            ]
        )
        sign = 1.0 if k % 2 == 0 else -1.0
        beta = sign * rng.uniform(0.01, 0.5)
        out.append((x, beta))
    # explicit near-vertical pitch both ways, both signs of beta at the extreme
    for th, b in ((1.5, 0.5), (-1.5, -0.5), (1.55, -0.3), (-1.55, 0.3)):
        out.append((np.array([1.2, 0.3, -0.4, th, 5.0, 0.02]), b))
    return out


CASES = _random_states(24, seed=20240601)


def _check(J, Jfd):
    scale = max(1.0, float(np.max(np.abs(Jfd))))
    err = float(np.max(np.abs(J - Jfd)))
    assert err <= JAC_TOL * scale, f"max abs error {err:.3e} > {JAC_TOL} x scale {scale:.3g}"


# -- Jacobians ------------------------------------------------------------------------------
def test_literal_variant_differs_from_odd(p_odd, p_literal, nu0):
    """Guard: the two quadratic-lift variants really are different models (so both get tested)."""
    x = np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    fo = remus(p_odd, nu0).f(x, -0.3)
    fl = remus(p_literal, nu0).f(x, -0.3)
    assert abs(fo[1] - fl[1]) > 1e-3
    # for positive incidence both readings coincide
    np.testing.assert_allclose(remus(p_odd, nu0).f(x, 0.3), remus(p_literal, nu0).f(x, 0.3), rtol=1e-12)


@pytest.mark.parametrize("variant", ["odd", "literal"])
def test_jacobians_match_finite_differences(variant, p_odd, p_literal, nu0):
    p = p_odd if variant == "odd" else p_literal
    d = remus(p, nu0, tau_f=20.0)
    cases = [(trim_state(U0), 0.0)] + CASES
    assert len(cases) >= 21
    assert any(b > 0 for _, b in cases) and any(b < 0 for _, b in cases)
    for x, beta in cases:
        A, B = d.jacobians(x, beta)
        Afd, Bfd = _fd_jac(lambda xx, bb: d.f(xx, bb), x, beta)
        _check(A, Afd)
        _check(B, Bfd)


@pytest.mark.parametrize("variant", ["odd", "literal"])
def test_euler_jacobians_match_finite_differences(variant, p_odd, p_literal, nu0):
    p = p_odd if variant == "odd" else p_literal
    d = remus(p, nu0, tau_f=20.0)
    h = 0.2
    for x, beta in [(trim_state(U0), 0.0)] + CASES:
        A, B = d.euler_jacobians(x, beta, h)
        Afd, Bfd = _fd_jac(lambda xx, bb: d.euler_step(xx, bb, h), x, beta)
        _check(A, Afd)
        _check(B, Bfd)
        # definition: I + h df/dx, h df/dbeta
        Ac, Bc = d.jacobians(x, beta)
        np.testing.assert_allclose(A, np.eye(NX) + h * Ac, rtol=0, atol=1e-14)
        np.testing.assert_allclose(B, h * Bc, rtol=0, atol=1e-14)


def test_jacobians_fill_given_arrays(dyn):
    """The in-place form (used by MPC/EKF) gives the same result and overwrites stale content."""
    x, beta = CASES[3]
    A = np.full((NX, NX), 7.0)
    B = np.full(NX, 7.0)
    dyn.jacobians(x, beta, A, B)
    A2, B2 = dyn.jacobians(x, beta)
    np.testing.assert_array_equal(A, A2)
    np.testing.assert_array_equal(B, B2)


# -- trim ------------------------------------------------------------------------------------
def test_trim_propeller_default(p_odd, nu0):
    assert nu0 == pytest.approx(14.93, rel=1e-3)


def test_trim_state_is_equilibrium(p_odd, nu0):
    x = trim_state(U0)
    np.testing.assert_array_equal(x, [U0, 0, 0, 0, 0, 0])
    f = remus(p_odd, nu0).f(x, 0.0)
    assert np.max(np.abs(f)) < 1e-10


@pytest.mark.parametrize("u0", [1.0, 2.0])
def test_trim_is_computed_for_other_speeds(p_odd, nu0, u0):
    nu = trim_propeller(p_odd, u0)
    assert abs(nu - nu0) > 1.0  # not the constant of 1.5 m/s
    f = remus(p_odd, nu).f(trim_state(u0), 0.0)
    assert abs(f[IU]) < 1e-10
    # and the 1.5 m/s propeller speed does not balance this speed
    assert abs(remus(p_odd, nu0).f(trim_state(u0), 0.0)[IU]) > 1e-3


def test_trim_rejects_nonpositive_speed(p_odd):
    with pytest.raises(ValueError):
        trim_propeller(p_odd, 0.0)


# -- open-loop figures -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def lin(dyn):
    return dyn.jacobians(trim_state(U0), 0.0)


def test_open_loop_eigenvalues(lin):
    A, _ = lin
    ev = np.linalg.eigvals(A)
    assert np.max(np.abs(ev.imag)) < 1e-9  # all real
    ev = np.sort(ev.real)
    # heave/pitch -4.25, -1.15; surge -1.06; x_f = -1/tau_f = -0.05; theta, kappa integrators 0, 0
    np.testing.assert_allclose(ev[:4], [-4.25, -1.15, -1.06, -1.0 / 20.0], rtol=1e-2)
    np.testing.assert_allclose(ev[4:], [0.0, 0.0], atol=1e-12)
    assert A[IU, IU] == pytest.approx(-1.06, rel=1e-2)  # surge decoupled at trim
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A[1:3, 1:3]).real), [-4.25, -1.15], rtol=1e-2)


def test_heave_pitch_block_and_input_column(lin):
    A, B = lin
    np.testing.assert_allclose(A[1:3, 1:3], [[-1.676, 0.514], [2.636, -3.727]], rtol=1e-2)
    np.testing.assert_allclose(B[1:3], [-0.620, -3.507], rtol=1e-2)
    assert B[IU] == 0.0 and np.all(B[3:] == 0.0)
    # kinematic rows at trim: theta_dot = q + x_f, kappa_dot = u0 theta - w
    np.testing.assert_array_equal(A[ITH], [0, 0, 1, 0, 0, 1])
    np.testing.assert_allclose(A[IK], [0, -1, 0, U0, 0, 0], atol=1e-15)


def test_beta_to_kappa_transfer_zeros(lin):
    """Zeros of beta -> kappa of the continuous linearisation at trim.

    Method 1: numerator of C (sI - A)^-1 B by ``scipy.signal.ss2tf`` on the
    (u, w, q, theta, kappa) subsystem (x_f does not reach kappa from beta; its
    pole -0.05 would only cancel), leading round-off coefficients (< 1e-9 of the
    largest) dropped. Method 2: invariant zeros, the finite generalized
    eigenvalues of the Rosenbrock pencil ([A B; C 0], diag(I, 0)) of the same
    subsystem. The zero -1.06 is the surge pole, which beta does not reach at
    trim (an input-decoupling zero); +5.29 is the right-half-plane zero
    responsible for the non-minimum-phase response.
    """
    A, B = lin
    idx = [0, 1, 2, 3, 4]
    As = A[np.ix_(idx, idx)]
    Bs = B[idx].reshape(5, 1)
    Cs = np.zeros((1, 5))
    Cs[0, 4] = 1.0
    num, _den = signal.ss2tf(As, Bs, Cs, np.zeros((1, 1)))
    num = num[0]
    num = np.where(np.abs(num) < 1e-9 * np.max(np.abs(num)), 0.0, num)
    num = np.trim_zeros(num, "f")
    zeros_tf = np.sort(np.roots(num).real)
    np.testing.assert_allclose(zeros_tf, [-3.44, -1.06, 5.29], rtol=1e-2)

    M = np.block([[As, Bs], [Cs, np.zeros((1, 1))]])
    E = np.block([[np.eye(5), np.zeros((5, 1))], [np.zeros((1, 6))]])
    ev = sla.eigvals(M, E)
    fin = np.sort(ev[np.isfinite(ev) & (np.abs(ev) < 1e6)].real)
    np.testing.assert_allclose(fin, [-3.44, -1.06, 5.29], rtol=1e-2)
    assert np.max(fin) > 0  # right half plane: non-minimum phase


# -- non-minimum-phase step response of the nonlinear plant ------------------------------------
@pytest.fixture(scope="module")
def step_response(p_odd, nu0):
    dt, T = 0.01, 5.0
    plant = Plant(remus(p_odd, nu0, tau_f=math.inf), FlatFloor(), dt, 10)
    z = np.zeros(NZ)
    z[:NX] = trim_state(U0)
    n = int(round(T / dt))
    t = np.arange(n + 1) * dt
    kap = np.zeros(n + 1)
    q = np.zeros(n + 1)
    for k in range(n):
        plant.step(z, 0.1, 0.0)
        kap[k + 1] = z[IK]
        q[k + 1] = z[IQ]
    return t, kap, q


def test_step_response_first_rises(step_response):
    t, kap, _ = step_response
    i = int(np.argmax(kap))
    assert 0.5e-3 <= kap[i] <= 2e-3, kap[i]
    assert 0.25 <= t[i] <= 0.45, t[i]
    assert np.all(kap[1 : i + 1] > 0)  # it goes up before it goes down


def test_step_response_zero_crossing_and_final(step_response):
    t, kap, _ = step_response
    i = int(np.argmax(kap))
    j = i + int(np.argmax(kap[i:] <= 0.0))  # first sample at or below zero after the peak
    assert kap[j] <= 0 < kap[j - 1]
    tc = t[j - 1] + (t[j] - t[j - 1]) * kap[j - 1] / (kap[j - 1] - kap[j])  # linear interpolation
    assert 0.45 <= tc <= 0.65, tc
    assert kap[-1] == pytest.approx(-1.9, abs=0.2)
    assert np.all(kap[j:] < 0)


def test_step_response_steady_pitch_rate(step_response):
    _, _, q = step_response
    assert q[-1] == pytest.approx(-0.153, rel=0.05)
    # steady: the last half second changes by well under 1 %
    assert abs(q[-1] - q[-51]) < 0.01 * abs(q[-1])


# -- parameter file errors ------------------------------------------------------------------
def _problems(data, source="v.yaml"):
    with pytest.raises(VehicleError) as ei:
        vehicle_from_dict(data, source)
    probs = ei.value.problems
    assert probs and all(p.startswith(f"{source}: ") for p in probs)
    return probs


def test_default_dict_is_valid(default_dict):
    p = vehicle_from_dict(copy.deepcopy(default_dict))
    assert p.m == 30.48 and p.Sw == pytest.approx(0.1714 * 0.0776)


def test_missing_key(default_dict):
    d = copy.deepcopy(default_dict)
    del d["rudder"]["chord_cw_m"]
    probs = _problems(d)
    assert any("rudder.chord_cw_m" in p and "missing" in p for p in probs), probs
    d = copy.deepcopy(default_dict)
    del d["mass_kg"]
    assert any("mass_kg" in p and "missing" in p for p in _problems(d))


def test_unknown_key(default_dict):
    d = copy.deepcopy(default_dict)
    d["propeller"]["pitch_ratio"] = 1.0
    probs = _problems(d)
    assert any("propeller.pitch_ratio" in p and "unknown" in p for p in probs), probs


def test_non_numeric_value(default_dict):
    d = copy.deepcopy(default_dict)
    d["rudder"]["C_xow"] = "abc"
    probs = _problems(d)
    assert any("rudder.C_xow" in p for p in probs), probs
    d = copy.deepcopy(default_dict)
    d["propeller"]["Ct"] = [0.4, "x", 0.0, 0.0]
    assert any("propeller.Ct" in p for p in _problems(d))
    d = copy.deepcopy(default_dict)
    d["rho_kgpm3"] = True  # a bool is not a number here
    assert any("rho_kgpm3" in p for p in _problems(d))


def test_non_positive_definite_inertia(default_dict):
    d = copy.deepcopy(default_dict)
    d["inertia_MI"] = [[31.41, 0.0, 0.0], [0.0, 65.98, 30.0], [0.0, 30.0, 8.33]]  # symmetric, indefinite
    probs = _problems(d)
    assert any("inertia_MI" in p and "positive definite" in p for p in probs), probs


def test_several_problems_reported_at_once(default_dict):
    d = copy.deepcopy(default_dict)
    del d["rudder"]["span_bw_m"]
    d["extra"] = 1
    d["mass_kg"] = "heavy"
    probs = _problems(d)
    for key in ("rudder.span_bw_m", "extra", "mass_kg"):
        assert any(key in p for p in probs), (key, probs)


def test_load_vehicle_file_errors(tmp_path, default_dict):
    d = copy.deepcopy(default_dict)
    del d["propeller"]["C_n"]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(d))
    with pytest.raises(VehicleError) as ei:
        load_vehicle(str(path))
    assert any("propeller.C_n" in p and str(path) in p for p in ei.value.problems)
    # relative path resolved against base_dir, and a good file loads
    good = tmp_path / "good.yaml"
    good.write_text(default_vehicle_text())
    p, text = load_vehicle("good.yaml", base_dir=tmp_path)
    assert text == default_vehicle_text() and p.name == "remus100"
    with pytest.raises(VehicleError):
        load_vehicle(str(tmp_path / "nope.yaml"))
    (tmp_path / "broken.yaml").write_text("rho_kgpm3: [1, 2\n")
    with pytest.raises(VehicleError) as ei:
        load_vehicle(str(tmp_path / "broken.yaml"))
    assert "invalid YAML" in ei.value.problems[0]


# -- vehicle size (geometric similitude) ------------------------------------------------------------
@pytest.mark.parametrize("L", [1.5, 2.0, 3.0])
def test_scaled_vehicle_time_constants_grow_with_length(L):
    """Same speed, L times larger: the (u, w, q) block's eigenvalues at trim scale exactly as 1/L
    (forces ~ rho U^2 L^2, masses ~ L^3), the trim propeller speed as 1/L, and the trim holds."""
    from auvsim.vehicle import trim_residual
    from auvsim.vehicle.params import scaled

    p, _ = load_vehicle("default")
    q = scaled(p, L)
    nu1, nuL = trim_propeller(p, U0), trim_propeller(q, U0)
    assert nuL == pytest.approx(nu1 / L, rel=1e-9)
    assert trim_residual(q, nuL, U0) == ""
    ev1 = np.sort(np.linalg.eigvals(remus(p, nu1, math.inf).jacobians(trim_state(U0), 0.0)[0][:3, :3]).real)
    evL = np.sort(np.linalg.eigvals(remus(q, nuL, math.inf).jacobians(trim_state(U0), 0.0)[0][:3, :3]).real)
    np.testing.assert_allclose(evL * L, ev1, rtol=1e-9)
    assert q.m == pytest.approx(p.m * L**3) and q.Sw == pytest.approx(p.Sw * L**2) and q.Dp == pytest.approx(p.Dp * L)
    assert q.MI[2, 2] == pytest.approx(p.MI[2, 2] * L**5) and q.MI[1, 2] == pytest.approx(p.MI[1, 2] * L**4)
    assert q.Dh[0, 0] == pytest.approx(p.Dh[0, 0] * L**2) and q.Dh[2, 2] == pytest.approx(p.Dh[2, 2] * L**4)
    assert (q.Czo, q.Cxo, q.Ct, q.Cn, q.rho) == (p.Czo, p.Cxo, p.Ct, p.Cn, p.rho)


def test_unit_scale_is_the_file_itself_and_both_vehicle_forms_validate():
    from auvsim.scenario import scenario_from_dict
    from auvsim.vehicle.params import scaled

    p, _ = load_vehicle("default")
    assert scaled(p, 1.0) is p
    base = {"name": "v", "initial": {"offset_m": 1.0}, "controller": {"model": "lti", "weights": {"mode": "constant"}}}
    a = scenario_from_dict({**base, "vehicle": "default"}, "s.yaml")
    b = scenario_from_dict({**base, "vehicle": {"file": "default", "length_scale": 2.5}}, "s.yaml")
    assert a.vehicle_ref.file == b.vehicle_ref.file == "default"
    assert (a.vehicle_ref.length_scale, b.vehicle_ref.length_scale) == (1.0, 2.5)
    from auvsim.core.errors import ScenarioError

    with pytest.raises(ScenarioError) as e:
        scenario_from_dict({**base, "vehicle": {"file": "default", "length_scale": 0}}, "s.yaml")
    assert any("vehicle" in p and "length_scale" in p for p in e.value.problems), e.value.problems


def test_a_vehicle_whose_trim_is_not_an_equilibrium_is_refused(tmp_path, default_dict):
    from auvsim.core.errors import ScenarioError
    from auvsim.loop.system import build
    from auvsim.scenario import scenario_from_dict

    d = copy.deepcopy(default_dict)
    d["damping_Dh"][2][0] = 5.0  # a pitch moment proportional to u^2 at trim
    path = tmp_path / "tilted.yaml"
    path.write_text(yaml.safe_dump(d))
    sc = scenario_from_dict(
        {
            "name": "t",
            "vehicle": str(path),
            "initial": {"offset_m": 1.0},
            "controller": {"model": "lti", "weights": {"mode": "constant"}},
        },
        "s.yaml",
    )
    with pytest.raises(ScenarioError) as e:
        build(sc, source="s.yaml")
    msg = e.value.problems[0]
    assert msg.startswith("s.yaml: vehicle:") and str(path) in msg and "not an equilibrium" in msg and "q_dot" in msg
