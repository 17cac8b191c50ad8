"""The remedies for LTV input chatter: input-rate weight and bound, trust region, free-response
linearisation, SQP re-linearisation; their validation, and their effect on the paper's case."""

from __future__ import annotations

import numpy as np
import pytest

from auvsim.loop.simulate import simulate
from auvsim.loop.system import build
from auvsim.scenario import ScenarioError, scenario_from_dict
from auvsim.vehicle import IK

DT = 0.2


def scen(offset=40.0, duration=40.0, model="ltv", **ctrl):
    c = {"model": model, "horizon_steps": 20, "weights": {"mode": "constant"}}
    for k, v in ctrl.items():
        if k == "dbeta":
            c["weights"]["dbeta"] = v
        else:
            c[k] = v
    return scenario_from_dict(
        {
            "name": "r",
            "duration_s": duration,
            "seed": 2,
            "initial": {"offset_m": offset},
            "estimator": {"kind": "truth"},
            "controller": c,
        },
        "test",
    )


def far_state(system, kappa=40.0):
    x = system.x_trim.copy()
    x[IK] = kappa
    return x


def test_rate_bound_holds_for_every_applied_input_and_plan():
    sc = scen(beta_rate_max_radps=0.5)
    system = build(sc)
    tr = simulate(system)
    d = np.diff(np.concatenate([[0.0], tr.beta_rad]))  # the first move is against 0 (the initial input)
    assert np.all(np.abs(d) <= 0.5 * DT + 1e-6)
    assert np.max(np.abs(d)) > 0.5 * DT * 0.99  # the bound is active, so the test means something
    plan_steps = np.diff(np.concatenate([[tr.beta_rad[-1]], system.controller.plan]))
    assert np.all(np.abs(plan_steps) <= 0.5 * DT + 1e-6)


def test_rate_weight_pulls_the_first_move_to_the_last_input():
    x = None
    firsts = {}
    for wd in (0.0, 1e3, 1e7):
        system = build(scen(dbeta=wd))
        m = system.controller
        x = far_state(system)
        m.u_prev = -0.3
        firsts[wd] = m.step(x).beta
    assert abs(firsts[1e7] - (-0.3)) < 1e-3 < abs(firsts[0.0] - (-0.3))
    assert abs(firsts[1e3] - (-0.3)) < abs(firsts[0.0] - (-0.3))


def test_rate_weight_in_the_cost_is_the_sum_of_squared_steps():
    """With only the rate weight (no state cost reachable: N = 1 and Rc = 0 do not remove the
    altitude term, so compare two QPs that differ by the rate weight alone)."""
    base = build(scen(dbeta=0.0)).controller
    rated = build(scen(dbeta=50.0)).controller
    x = far_state(build(scen()))
    for m in (base, rated):
        m.u_prev = 0.1
        m.step(x.copy())
    N = base.N
    D = np.eye(N) - np.eye(N, k=-1)
    H_diff = rated.qp.H[:N, :N] - base.qp.H[:N, :N]
    np.testing.assert_allclose(H_diff, 50.0 * D.T @ D, atol=1e-9)
    c_diff = rated.qp.c[:N] - base.qp.c[:N]
    expected = 50.0 * (D.T @ D) @ rated.bnom
    expected[0] -= 50.0 * 0.1
    np.testing.assert_allclose(c_diff, expected, atol=1e-9)


def test_trust_region_bounds_the_deviation_from_the_linearisation_point():
    system = build(scen(ltv={"trust_region_rad": 0.05}))
    m = system.controller
    x = far_state(system)
    m.plan[:] = np.linspace(0.3, -0.3, m.N)
    m.step(x)
    assert np.all(np.abs(m.plan - np.clip(m.bnom, -0.5, 0.5)) <= 0.05 + 1e-6)
    tr = simulate(build(scen(ltv={"trust_region_rad": 0.05})))
    assert np.all(np.abs(np.diff(tr.beta_rad)) <= 0.5 + 1e-9)


def test_free_response_linearises_about_zero_input():
    system = build(scen(ltv={"linearise_about": "free_response"}))
    m = system.controller
    x = far_state(system)
    m.plan[:] = 0.4
    m.step(x)
    assert np.all(m.bnom == 0.0)
    np.testing.assert_array_equal(m.tail, np.append(np.full(m.N - 1, 0.4), 0.0))
    xr = x.copy()
    for i in range(m.N):
        xr = system.dyn_model.euler_step(xr, 0.0, DT)
        np.testing.assert_allclose(m.xnom[i + 1], xr, rtol=1e-12, atol=1e-12)


def test_sqp_iterations_converge_to_a_fixed_point_of_the_linearisation():
    """With many re-linearisations the plan is (nearly) a fixed point: linearising about it and
    solving again returns it, which is the first-order optimality of the nonlinear problem."""
    system = build(scen(sqp_iterations=40))
    m = system.controller
    x = system.x_trim.copy()
    x[IK] = 3.0
    info = m.step(x)
    assert info.status == 1
    p = m.plan.copy()
    m.bnom[:] = p
    assert m.linearise(x)
    m.build_qp(x)
    assert m.solve() == 1
    np.testing.assert_allclose(m.plan, p, atol=1e-4)


def test_sqp_iterations_count_every_solve():
    one = build(scen(sqp_iterations=1)).controller
    three = build(scen(sqp_iterations=3)).controller
    x = far_state(build(scen()))
    i1 = one.step(x.copy()).iterations
    i3 = three.step(x.copy()).iterations
    assert i3 > 2 * i1 * 0.6  # three PIQP solves (each about as many iterations) are summed


@pytest.mark.parametrize(
    "ctrl, key",
    [
        ({"model": "lti", "sqp_iterations": 3}, "controller.sqp_iterations"),
        ({"model": "lti", "ltv": {"trust_region_rad": 0.1}}, "controller.ltv"),
        ({"model": "ltv", "beta_rate_max_radps": 0}, "controller.beta_rate_max_radps"),
        ({"model": "ltv", "sqp_iterations": 0}, "controller.sqp_iterations"),
        ({"model": "ltv", "ltv": {"linearise_about": "origin"}}, "controller.ltv.linearise_about"),
    ],
)
def test_bad_remedy_options_name_the_key(ctrl, key):
    c = {"weights": {"mode": "constant"}, **ctrl}
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict({"name": "x", "initial": {"offset_m": 1.0}, "controller": c}, "f.yaml")
    assert any(key in p for p in e.value.problems), e.value.problems


def test_remedies_reduce_chatter_on_the_paper_case():
    """Fig. 5's case (LTV, constant weight, 50 m): the plain LTV input chatters; linearising about
    the free response or a trust region removes most of it (total variation, 120 s)."""
    tv = {}
    for name, extra in {
        "plain": {},
        "free": {"ltv": {"linearise_about": "free_response"}},
        "trust": {"ltv": {"trust_region_rad": 0.1}},
    }.items():
        tr = simulate(build(scen(offset=50.0, duration=120.0, **{**{"horizon_steps": 30}, **extra})))
        tv[name] = float(np.sum(np.abs(np.diff(tr.beta_rad))))
        assert abs(tr.state[-1, IK]) < 1.0, name  # still converges
    assert tv["free"] < 0.1 * tv["plain"] and tv["trust"] < 0.2 * tv["plain"], tv


def test_sweep_over_remedy_options(cli, tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(
        "name: sw\nduration_s: 4\ninitial: {offset_m: 10}\n"
        "controller: {model: ltv, horizon_steps: 8, weights: {mode: constant}}\n"
    )
    res = cli(
        "sweep",
        p,
        "--offsets",
        "10:20:10",
        "--set",
        "controller.sqp_iterations=1,3",
        "--set",
        "controller.ltv.linearise_about=shifted_tail,free_response",
        "--workers",
        "1",
        "-o",
        tmp_path / "o.h5",
        "-q",
        "--summary-only",
    )
    assert res.exit_code == 0, res.stderr
    import h5py

    with h5py.File(tmp_path / "o.h5") as f:
        rows = f["cases"][:]
    assert len(rows) == 8
    assert set(rows["controller.sqp_iterations"]) == {1.0, 3.0}
    assert {v.decode() for v in rows["controller.ltv.linearise_about"]} == {"shifted_tail", "free_response"}
