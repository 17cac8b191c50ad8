"""Tests of auvsim/mpc: LQR equivalence, weights, bounds, LTV linearisation, soft bounds, fallback.

Tolerances: PIQP (interior point) is run with the scenario defaults eps_abs = 1e-8,
eps_rel = 1e-9; unconstrained first moves are compared with the Riccati gain to
1e-6 absolute + 1e-5 relative, bound checks allow 1e-6.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvsim.loop.system import build
from auvsim.mpc.base import STATUS_NAMES, Status
from auvsim.mpc.piqp_backend import DenseQP
from auvsim.scenario import scenario_from_dict
from auvsim.vehicle import IK, ITH, NX, load_vehicle, trim_propeller, trim_state
from auvsim.vehicle.default import dynamics as remus

SOLVED = Status.SOLVED

U0 = 1.5
DT = 0.2
ATOL, RTOL = 1e-6, 1e-5
BOUND_TOL = 1e-6

NZ = NX + 3  # the plant state: the vehicle's six, X, Z, theta* (auvsim.world.plant)


def scenario(model="lti", N=30, mode="constant", beta_max=0.5, state_bounds=None, weights=None):
    w = {"mode": mode}
    if weights:
        w.update(weights)
    c = {"model": model, "horizon_steps": N, "beta_max_rad": beta_max, "weights": w}
    if state_bounds is not None:
        c["state_bounds"] = state_bounds
    d = {
        "name": "test",
        "dt_s": DT,
        "cruise_speed_mps": U0,
        "initial": {"offset_m": 0.0},
        "seafloor": {"model": "flat"},
        "estimator": {"kind": "truth"},
        "controller": c,
    }
    return scenario_from_dict(d, "test")


@pytest.fixture(scope="module")
def euler_lin():
    """The Euler linearisation at trim, built independently of the controller."""
    p, _ = load_vehicle("default")
    d = remus(p, trim_propeller(p, U0), tau_f=20.0)  # the model's default tau_s
    return d.euler_jacobians(trim_state(U0), 0.0, DT)


def riccati_first_gain(A, B, Q, Pc, N):
    """Finite-horizon LQR: min sum_{i=1..N} x_i'Q x_i + sum_{i=0..N-1} Pc u_i^2, S = Q.

    Backward recursion P_N = S, P_k = Q + A'P A - A'P B (Pc + B'P B)^-1 B'P A;
    the first move is u_0 = -K_0 x_0 with K_0 = (Pc + B'P_1 B)^-1 B'P_1 A.
    """
    P = Q.copy()  # P_N
    for _ in range(N - 1):  # P_{N-1} .. P_1
        K = (B @ P @ A) / (Pc + B @ P @ B)
        P = Q + A.T @ P @ A - np.outer(A.T @ P @ B, K)
        P = 0.5 * (P + P.T)
    return (B @ P @ A) / (Pc + B @ P @ B)


def predicted_states(mpc):
    """x_{1..N} = xnom_{1..N} + Gamma z of the last solved QP."""
    z = mpc.qp.solution[: mpc.N]
    return mpc.xnom[1:] + np.einsum("isj,j->is", mpc.Gam, z)


def _near_trim_states(n, seed, scale=1.0):
    rng = np.random.default_rng(seed)
    s = np.array([0.05, 0.05, 0.05, 0.05, 2.0, 1e-3]) * scale
    return [trim_state(U0) + rng.normal(size=NX) * s for _ in range(n)]


# -- unconstrained LTI MPC == finite-horizon LQR ------------------------------------------------
@pytest.mark.parametrize("N", [5, 30])
def test_lti_unconstrained_equals_lqr(N, euler_lin):
    sysm = build(scenario("lti", N=N, beta_max=math.pi / 2))
    mpc = sysm.controller
    A, B = euler_lin
    A2, B2 = sysm.dyn_model.euler_jacobians(sysm.x_trim, 0.0, DT)
    np.testing.assert_allclose(A2, A, atol=1e-15)
    np.testing.assert_allclose(B2, B, atol=1e-15)
    Rc, Pc = 10.0, 150.0  # schema defaults
    assert mpc.cost.Rc == Rc
    Q = np.diag([0, 0, 0, Rc, 1, 0.0])
    K0 = riccati_first_gain(A, B, Q, Pc, N)
    moved = []
    for x in _near_trim_states(6, seed=N):  # several steps of one controller (H set up once)
        info = mpc.step(x)
        assert info.status == SOLVED
        assert info.weight == Pc
        # bound inactive over the whole plan
        assert np.max(np.abs(mpc.plan)) < math.pi / 2 - 0.1
        ref = float(-K0 @ (x - sysm.x_trim))
        assert info.beta == pytest.approx(ref, abs=ATOL, rel=RTOL)
        moved.append(abs(ref))
    assert max(moved) > 1e-3  # non-trivial moves


@pytest.mark.parametrize("N", [5, 30])
def test_state_dependent_weight_equals_lqr(N, euler_lin):
    a, b = 0.3, 7.0
    sysm = build(scenario("lti", N=N, mode="state_dependent", beta_max=math.pi / 2, weights={"a": a, "b": b}))
    mpc = sysm.controller
    A, B = euler_lin
    Q = np.diag([0, 0, 0, 10.0, 1, 0.0])
    weights = []
    for x in _near_trim_states(6, seed=100 + N):
        info = mpc.step(x)
        assert info.status == SOLVED
        Pc = a * x[IK] ** 2 + b
        assert info.weight == pytest.approx(Pc, rel=1e-14)
        weights.append(Pc)
        assert np.max(np.abs(mpc.plan)) < math.pi / 2 - 0.1
        ref = float(-riccati_first_gain(A, B, Q, Pc, N) @ (x - sysm.x_trim))
        assert info.beta == pytest.approx(ref, abs=ATOL, rel=RTOL)
    assert max(weights) - min(weights) > 1.0  # the weight really varied between steps


# -- input bounds -----------------------------------------------------------------------------
@pytest.mark.parametrize("model", ["lti", "ltv"])
def test_input_bounds_hold_from_far_off(model):
    sysm = build(scenario(model, N=30, beta_max=0.5))
    mpc, plant = sysm.controller, sysm.plant
    z = np.zeros(NZ)
    z[:NX] = sysm.x_trim
    z[IK] = 50.0
    z[ITH] = -0.3
    betas = []
    for _ in range(40):
        info = mpc.step(z[:NX])
        assert info.status == SOLVED
        assert np.all(np.abs(mpc.plan) <= 0.5 + BOUND_TOL)
        betas.append(info.beta)
        plant.step(z, info.beta, 0.0)
    betas = np.array(betas)
    assert np.all(np.abs(betas) <= 0.5 + BOUND_TOL)
    assert np.max(np.abs(betas)) > 0.5 - 1e-4  # the bound was active at least once


# -- LTV ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("kappa", [-3.0, 0.5, 10.0])
def test_ltv_zero_tail_equals_lti_altitude_offset(kappa):
    """kappa does not enter f, so from trim + kappa offset the LTV rollout (zero tail) stays at
    the trim linearisation: the first moves must agree to solver accuracy."""
    x = trim_state(U0)
    x[IK] = kappa
    lti = build(scenario("lti")).controller
    ltv = build(scenario("ltv")).controller
    assert np.all(ltv.plan == 0.0)
    bl = lti.step(x).beta
    bv = ltv.step(x).beta
    assert abs(bl) > 1e-2
    assert bv == pytest.approx(bl, abs=1e-8, rel=1e-7)


def test_ltv_zero_tail_close_to_lti_near_origin():
    """For a small generic perturbation (all states, |dx| ~ 1e-3 of the spread above) the two
    first moves differ only at second order: relative difference < 5e-3."""
    rng = np.random.default_rng(3)
    for _ in range(3):
        dx = rng.normal(size=NX) * np.array([1, 1, 1, 1, 20, 0.01]) * 1e-3
        x = trim_state(U0) + dx
        bl = build(scenario("lti")).controller.step(x).beta
        bv = build(scenario("ltv")).controller.step(x).beta
        assert abs(bl) > 1e-5
        assert abs(bv - bl) < 5e-3 * abs(bl)


def test_ltv_linearisation_along_shifted_tail():
    sysm = build(scenario("ltv", N=20, beta_max=0.5))
    mpc, d = sysm.controller, sysm.dyn_model
    x0 = sysm.x_trim.copy()
    x0[IK] = 8.0
    x0[ITH] = 0.1
    x0[1] = 0.05
    info = mpc.step(x0)
    assert info.status == SOLVED
    plan1 = mpc.plan.copy()
    assert np.max(np.abs(plan1[1:])) > 1e-2  # a non-trivial tail
    x1 = d.euler_step(x0, plan1[0], DT)
    info = mpc.step(x1)
    assert info.status == SOLVED
    tail = np.append(plan1[1:], 0.0)
    np.testing.assert_array_equal(mpc.bnom, tail)
    xr = x1.copy()
    np.testing.assert_array_equal(mpc.xnom[0], x1)
    for i in range(mpc.N):
        Ai, Bi = d.euler_jacobians(xr, tail[i], DT)
        np.testing.assert_allclose(mpc.A[i], Ai, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(mpc.B[i], Bi, rtol=1e-12, atol=1e-14)
        xr = d.euler_step(xr, tail[i], DT)
        np.testing.assert_allclose(mpc.xnom[i + 1], xr, rtol=1e-12, atol=1e-12)
    # the linearisation really varies along the tail
    assert np.max(np.abs(mpc.A[0] - mpc.A[-1])) > 1e-4
    # and the applied plan is tail + QP deviation
    np.testing.assert_allclose(mpc.plan, np.clip(tail + mpc.qp.solution[: mpc.N], -0.5, 0.5), atol=1e-15)


def test_ltv_predicted_states_match_linearised_rollout():
    """The condensed prediction xnom + Gamma z equals rolling the LTV model forward with the plan."""
    sysm = build(scenario("ltv", N=15, beta_max=0.5))
    mpc = sysm.controller
    x0 = sysm.x_trim.copy()
    x0[IK] = 4.0
    mpc.step(x0)
    plan = mpc.plan.copy()
    x1 = sysm.dyn_model.euler_step(x0, plan[0], DT)
    mpc.step(x1)
    xp = predicted_states(mpc)
    dz = mpc.qp.solution[: mpc.N]
    dx = np.zeros(NX)
    for i in range(mpc.N):
        dx = mpc.A[i] @ dx + mpc.B[i] * dz[i]
        np.testing.assert_allclose(xp[i], mpc.xnom[i + 1] + dx, atol=1e-10)
    assert np.max(np.abs(dz)) > 1e-3


@pytest.mark.parametrize("mode", ["constant", "state_dependent"])
def test_ltv_plan_minimises_paper_cost(mode):
    """With a non-zero tail and inactive bounds, the LTV plan is the unconstrained minimiser of
    eq. (28) on the linearised model: J(beta) = sum_{i=1..N} (kappa_i^2 + Rc theta_i^2)
    + sum_{i=0..N-1} Pc beta_i^2, with x_{i+1} = xnom_{i+1} + dx_{i+1},
    dx_{i+1} = A_i dx_i + B_i (beta_i - beta*_i). J is quadratic, so central differences
    give its gradient exactly up to round-off; it must vanish at the plan."""
    sysm = build(scenario("ltv", N=20, mode=mode, beta_max=math.pi / 2))
    mpc = sysm.controller
    x0 = sysm.x_trim.copy()
    x0[IK], x0[ITH], x0[1] = 3.0, 0.05, 0.02
    mpc.step(x0)
    x1 = sysm.dyn_model.euler_step(x0, mpc.plan[0], DT)
    info = mpc.step(x1)
    assert info.status == SOLVED
    assert np.max(np.abs(mpc.bnom)) > 1e-2
    assert np.max(np.abs(mpc.plan)) < math.pi / 2 - 0.1
    Pc = info.weight
    A, B, xn, bstar = mpc.A.copy(), mpc.B.copy(), mpc.xnom.copy(), mpc.bnom.copy()

    def J(beta):
        dx = np.zeros(NX)
        cost = 0.0
        for i in range(len(beta)):
            dx = A[i] @ dx + B[i] * (beta[i] - bstar[i])
            x = xn[i + 1] + dx
            cost += x[IK] ** 2 + 10.0 * x[ITH] ** 2 + Pc * beta[i] ** 2
        return cost

    def grad(beta, h=1e-4):
        g = np.zeros(len(beta))
        for j in range(len(beta)):
            e = np.zeros(len(beta))
            e[j] = h
            g[j] = (J(beta + e) - J(beta - e)) / (2 * h)
        return g

    g0 = np.linalg.norm(grad(bstar))
    gs = np.linalg.norm(grad(mpc.plan))
    assert g0 > 1e-2
    assert gs < 1e-6 * g0 + 1e-8, (gs, g0)
    assert J(mpc.plan) < J(bstar)


# -- soft state bounds ----------------------------------------------------------------------
@pytest.mark.parametrize("model", ["lti", "ltv"])
def test_soft_pitch_bound_respected_or_slack(model):
    pmax = 0.3
    free = build(scenario(model, N=30, beta_max=0.5)).controller
    sysm = build(scenario(model, N=30, beta_max=0.5, state_bounds={"pitch_max_rad": pmax}))
    mpc, plant = sysm.controller, sysm.plant
    z = np.zeros(NZ)
    z[:NX] = sysm.x_trim
    z[IK] = 50.0
    # without the bound the plan would pitch beyond 0.3 rad
    free.step(z[:NX])
    assert np.max(np.abs(predicted_states(free)[:, ITH])) > pmax + 0.1
    worst = 0.0
    for _ in range(40):
        info = mpc.step(z[:NX])
        assert info.status == SOLVED
        assert info.slack_pitch >= 0.0
        th = predicted_states(mpc)[:, ITH]
        assert np.max(np.abs(th)) <= pmax + info.slack_pitch + BOUND_TOL
        worst = max(worst, float(np.max(np.abs(th))))
        plant.step(z, info.beta, 0.0)
    assert worst > pmax - 1e-3  # the bound was active
    assert abs(z[ITH]) < pmax + 0.05  # and the real pitch stayed near it


@pytest.mark.parametrize("model", ["lti", "ltv"])
def test_soft_pitch_bound_infeasible_start_uses_slack(model):
    pmax = 0.3
    mpc = build(scenario(model, N=30, beta_max=0.5, state_bounds={"pitch_max_rad": pmax})).controller
    x = trim_state(U0)
    x[ITH] = 0.6  # theta_1 = theta_0 + h (q + x_f) = 0.6 whatever beta is
    info = mpc.step(x)
    assert info.status == SOLVED
    assert info.slack_pitch >= 0.6 - pmax - 1e-6
    th = predicted_states(mpc)[:, ITH]
    assert np.max(np.abs(th)) <= pmax + info.slack_pitch + BOUND_TOL
    assert abs(info.beta) <= 0.5 + BOUND_TOL


# -- fallback -------------------------------------------------------------------------------------
def _good_step(model, beta_max=0.5):
    sysm = build(scenario(model, N=30, beta_max=beta_max))
    mpc = sysm.controller
    x = sysm.x_trim.copy()
    x[IK] = 5.0
    info = mpc.step(x)
    assert info.status == SOLVED
    prev = mpc.plan.copy()
    assert np.max(np.abs(prev[1:])) > 1e-2
    return mpc, x, prev


@pytest.mark.parametrize("model", ["lti", "ltv"])
def test_fallback_on_max_iter(model):
    mpc, x, prev = _good_step(model)
    mpc.qp._solver.settings.max_iter = 1
    info = mpc.step(x)  # must not raise
    assert info.status != SOLVED
    assert STATUS_NAMES.get(info.status, "").startswith("max_iter")
    expected = np.clip(np.append(prev[1:], 0.0), -0.5, 0.5)
    np.testing.assert_array_equal(mpc.plan, expected)
    assert info.beta == expected[0]
    assert math.isnan(info.slack_pitch)


@pytest.mark.parametrize("model", ["lti", "ltv"])
def test_fallback_on_solver_failure_is_clipped(model, monkeypatch):
    mpc, x, prev = _good_step(model)
    new_max = 0.5 * float(np.max(np.abs(prev[1:])))
    mpc.beta_max = new_max  # makes the clipping of the shifted tail visible
    monkeypatch.setattr(DenseQP, "solve", lambda self, **flags: -2)
    info = mpc.step(x)
    assert info.status == -2
    expected = np.clip(np.append(prev[1:], 0.0), -new_max, new_max)
    assert np.any(np.abs(np.append(prev[1:], 0.0)) > new_max)
    np.testing.assert_array_equal(mpc.plan, expected)
    assert info.beta == expected[0]
    # a second failure shifts again
    info = mpc.step(x)
    np.testing.assert_array_equal(mpc.plan, np.clip(np.append(expected[1:], 0.0), -new_max, new_max))


@pytest.mark.parametrize("model", ["lti", "ltv"])
def test_fallback_on_non_finite_estimate(model):
    """A non-finite estimate makes the prediction non-finite: status -8, no solve, shifted tail."""
    mpc, x, prev = _good_step(model)
    bad = x.copy()
    bad[ITH] = math.nan
    info = mpc.step(bad)
    assert info.status == -8
    assert info.iterations == 0 and math.isnan(info.weight)
    expected = np.clip(np.append(prev[1:], 0.0), -0.5, 0.5)
    np.testing.assert_array_equal(mpc.plan, expected)
    assert info.beta == expected[0]
    # and the controller recovers on the next good estimate
    assert mpc.step(x).status == SOLVED


def _ltv_with_everything():
    """An LTV controller with both soft bounds, the input-rate weight and the state-dependent
    weight, its QP built at a manoeuvring state (linearised along a non-zero tail)."""
    sc = scenario(
        "ltv",
        N=10,
        mode="state_dependent",
        beta_max=0.5,
        state_bounds={"pitch_max_rad": 0.3, "altitude_min_m": 45.0, "slack_weight": 50.0},
        weights={"mode": "state_dependent", "dbeta": 20.0},
    )
    system = build(sc)
    mpc = system.controller
    x = system.x_trim.copy()
    x[IK], x[ITH] = 3.0, 0.2
    mpc.plan[:] = np.linspace(0.2, -0.1, mpc.N)  # a previous plan: its shifted tail is the point
    mpc.u_prev = 0.15
    from auvsim.mpc import condensed as _c

    _c.mpc_prepare(mpc.arena.buf, mpc.slots)
    assert mpc.linearise(x)
    Pc = mpc.build_qp(x)
    return system, mpc, x, Pc


def _paper_cost_on_prediction(mpc, Pc, z):
    """J (eq. 28 with the rate weight and the slack penalty, from auvsim.mpc.cost, the functions
    NMPC builds its objective from) of the QP's decision ``z`` on the QP's own linear prediction."""
    N, cost = mpc.N, mpc.cost
    dz, s = z[:N], z[N:]
    beta = mpc.bnom + dz
    x = mpc.xnom[1:] + np.einsum("ijk,k->ij", mpc.Gam, dz)
    J = sum(cost.stage_state(x[i]) for i in range(N)) + Pc * np.sum(beta**2)
    J += cost.dbeta * np.sum(np.diff(np.r_[mpc.u_prev, beta]) ** 2)
    return J + sum(cost.slack_penalty(v) for v in s)


def test_the_qp_minimises_half_the_paper_cost():
    """The condensed QP's whole objective 1/2 z'Hz + c'z is J / 2 up to a constant, for every
    decision (moves and slacks): tracking, input weight, rate weight and slack penalty all at
    the same relative weight as in J (the slacks were at twice it)."""
    _system, mpc, _x, Pc = _ltv_with_everything()
    H, c = mpc.qp.H, mpc.qp.c
    assert mpc.n_slack == 2

    def qp(z):
        return 0.5 * z @ H @ z + c @ z

    rng = np.random.default_rng(7)
    z0 = np.zeros(mpc.N + 2)
    for _ in range(6):
        z = np.r_[rng.normal(0, 0.1, mpc.N), rng.uniform(0, 2, 2)]
        lhs = qp(z) - qp(z0)
        rhs = 0.5 * (_paper_cost_on_prediction(mpc, Pc, z) - _paper_cost_on_prediction(mpc, Pc, z0))
        assert lhs == pytest.approx(rhs, rel=1e-9, abs=1e-9)


def test_the_qp_and_nmpc_weigh_a_slack_against_tracking_alike():
    """On the same plan (the LTV's linearisation point, where the QP's prediction is the Euler
    model's, the one NMPC uses) the slacks change NMPC's objective J by twice what they change
    the QP's J / 2, and the plan's moves change both in the same ratio."""
    pytest.importorskip("casadi")
    from auvsim.mpc.nmpc import NMPC

    system, mpc, x, Pc = _ltv_with_everything()
    sc = system.scenario
    spec = sc.controller.model_dump()
    spec.update(model="nmpc")
    for k in ("qp_solver", "solver", "sqp_iterations", "ltv"):
        spec.pop(k, None)
    from auvsim.mpc.base import ControllerContext
    from auvsim.mpc.spec import NMPCSpec

    nm = NMPC(
        NMPCSpec.model_validate(spec),
        ControllerContext(system.dyn_model, sc.dt_s, system.x_trim, sc.reference.altitude_m),
    )
    N = mpc.N

    def nmpc_J(beta, s):
        X = np.zeros((N + 1, NX))
        X[0] = x
        for i in range(N):
            X[i + 1] = nm.dyn.euler_step(X[i], beta[i], sc.dt_s)
        zz = np.r_[X.reshape(-1), beta, s]  # column-major X (NX, N+1) flattened = row-major (N+1, NX)
        return float(nm.objective(zz, np.array([Pc, mpc.u_prev])))

    X = np.zeros((N + 1, NX))
    X[0] = x
    for i in range(N):
        X[i + 1] = nm.dyn.euler_step(X[i], mpc.bnom[i], sc.dt_s)
    np.testing.assert_allclose(mpc.xnom, X, rtol=1e-12, atol=1e-12)  # the QP's prediction at z = 0 is NMPC's
    H, c = mpc.qp.H, mpc.qp.c

    def qp(z):
        return 0.5 * z @ H @ z + c @ z

    zero = np.zeros(N)
    for s in ([0.5, 0.0], [0.0, 1.3], [2.0, 0.7]):
        s = np.array(s)
        d_nmpc = nmpc_J(mpc.bnom, s) - nmpc_J(mpc.bnom, np.zeros(2))
        d_qp = qp(np.r_[zero, s]) - qp(np.r_[zero, 0.0, 0.0])
        assert d_nmpc == pytest.approx(2.0 * d_qp, rel=1e-12)
    # a small change of the moves: the same ratio, to first order (the QP's model is the linearisation)
    dz = 1e-4 * np.linspace(1, -1, N)
    d_nmpc = nmpc_J(mpc.bnom + dz, np.zeros(2)) - nmpc_J(mpc.bnom, np.zeros(2))
    d_qp = qp(np.r_[dz, 0.0, 0.0]) - qp(np.zeros(N + 2))
    assert d_nmpc == pytest.approx(2.0 * d_qp, rel=1e-3)
