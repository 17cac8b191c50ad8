"""The compiled kernels against their own uncompiled code, and the hot loop's memory.

Tolerance: the compiled and the interpreted path run the same IEEE operations in
the same order (no fastmath), so they agree to a few ulps; we allow 1e-12 relative.
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from auvsim.core.jit import COMPILED
from auvsim.estimation import algebra, ekf
from auvsim.loop.simulate import simulate
from auvsim.loop.system import build
from auvsim.mpc import condensed
from auvsim.scenario import scenario_from_dict
from auvsim.seafloor import SinusoidFloor, TableFloor
from auvsim.seafloor.base import profile_height, profile_slopes
from auvsim.vehicle import load_vehicle, trim_propeller
from auvsim.vehicle.default import dynamics as remus
from auvsim.vehicle.dynamics import model_cont, model_euler
from auvsim.world.plant import plant_step

pytestmark = pytest.mark.skipif(not COMPILED, reason="numba not installed: only the pure-Python path exists")

RTOL = 1e-12


@pytest.fixture(scope="module")
def P():
    """The default vehicle as the kernels take it: its parameters and generated kernels ``(P, fns)``."""
    p, _ = load_vehicle("default")
    return remus(p, trim_propeller(p, 1.5), 20.0, 5e-4).vm


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 6))
    x[:, 0] = rng.uniform(0.5, 3.0, n)
    x[:, 1] = rng.uniform(-1, 1, n)
    x[:, 2] = rng.uniform(-1.5, 1.5, n)
    x[:, 3] = rng.uniform(-1.5, 1.5, n)
    x[:, 4] = rng.uniform(-50, 50, n)
    x[:, 5] = rng.uniform(-1e-3, 1e-3, n)
    return x, rng.uniform(-0.5, 0.5, n)


def _both(fn, *args):
    """Call the compiled and the Python version on copies of the arguments; return both argument sets."""
    a1 = [np.array(a, copy=True) if isinstance(a, np.ndarray) else a for a in args]
    a2 = [np.array(a, copy=True) if isinstance(a, np.ndarray) else a for a in args]
    r1 = fn(*a1)
    r2 = fn.py_func(*a2)
    return (r1, a1), (r2, a2)


def _same(o1, o2):
    (r1, a1), (r2, a2) = o1, o2
    for x, y in zip(a1, a2):
        if isinstance(x, np.ndarray):
            np.testing.assert_allclose(x, y, rtol=RTOL, atol=1e-300)
    if isinstance(r1, tuple):
        for u, v in zip(r1, r2):
            np.testing.assert_allclose(np.asarray(u, dtype=float), np.asarray(v, dtype=float), rtol=RTOL)
    elif r1 is not None and not isinstance(r1, np.ndarray):
        assert r1 == pytest.approx(r2, rel=RTOL)


def test_dynamics_kernels_match_python(P):
    """The generated kernels compiled (C functions called by address) against their Python twins."""
    xs, bs = _states(20)
    for x, b in zip(xs, bs):
        _same(*_both(model_cont, P, x, b, 0.3, np.zeros(6), np.zeros((6, 6)), np.zeros(6)))
        _same(*_both(model_euler, P, x, b, 0.2, np.zeros(6), np.zeros((6, 6)), np.zeros(6)))


def test_euler_step_is_the_continuous_model_stepped(P):
    """x+ = x + h f(x) and its Jacobians I + h A, h B, against the continuous kernels."""
    xs, bs = _states(10, seed=3)
    for x, b in zip(xs, bs):
        out, A, B = np.zeros(6), np.zeros((6, 6)), np.zeros(6)
        model_euler(P, x, b, 0.2, out, A, B)
        f, Ac, Bc = np.zeros(6), np.zeros((6, 6)), np.zeros(6)
        model_cont(P, x, b, 0.0, f, Ac, Bc)
        np.testing.assert_allclose(out, x + 0.2 * f, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(A, np.eye(6) + 0.2 * Ac, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(B, 0.2 * Bc, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("floor", ["noise", "sinusoid", "table"])
def test_plant_step_matches_python(P, floor):
    if floor == "noise":
        profiled, fp = False, np.zeros(2)
    elif floor == "sinusoid":
        profiled, fp = True, SinusoidFloor(5.0, 200.0).profile()
    else:
        d = np.linspace(0, 400, 9)
        profiled, fp = True, TableFloor(d, 3.0 * np.sin(d / 60.0)).profile()
    z = np.array([1.5, 0.1, -0.05, 0.2, 10.0, 2e-4, 37.0, 60.0, 0.01])
    _same(*_both(plant_step, P, z, 0.3, 0.7, 0.2, 10, profiled, fp, np.zeros((6, 9))))


def test_profile_evaluation_matches_scipy_and_the_sinusoid():
    """The compiled profile (H, H', H'') against scipy's spline (linear beyond the ends) and
    against the closed-form sinusoid."""
    from scipy.interpolate import CubicSpline

    d = np.linspace(0, 400, 9)
    h = 3.0 * np.sin(d / 60.0)
    fp = TableFloor(d, h).profile()
    cs = CubicSpline(d, h, bc_type="natural")
    for X in (-10.0, 0.0, 13.7, 199.9, 250.0, 400.0, 450.0):
        e = min(max(X, 0.0), 400.0)
        want = (float(cs(e) + cs(e, 1) * (X - e)), float(cs(e, 1)), float(cs(e, 2)) if e == X else 0.0)
        g1, g2 = profile_slopes(fp, X)
        assert profile_height(fp, X) == pytest.approx(want[0], rel=1e-12, abs=1e-12)
        assert g1 == pytest.approx(want[1], rel=1e-12, abs=1e-14)
        assert g2 == pytest.approx(want[2], rel=1e-12, abs=1e-14)
    sf = SinusoidFloor(5.0, 200.0)
    k = 2 * np.pi / 200.0
    for X in (-10.0, 0.0, 37.0, 512.0):
        assert profile_height(sf.profile(), X) == pytest.approx(5.0 * np.sin(k * X), abs=1e-12)
        g1, g2 = profile_slopes(sf.profile(), X)
        assert g1 == pytest.approx(5.0 * k * np.cos(k * X), abs=1e-14)
        assert g2 == pytest.approx(-5.0 * k * k * np.sin(k * X), abs=1e-14)


def test_mpc_kernels_match_python_and_dense_recursion(P):
    N = 12
    rng = np.random.default_rng(5)
    plan = rng.uniform(-0.5, 0.5, N)
    x0 = np.array([1.5, 0.05, -0.1, -0.3, 20.0, 1e-4])
    bnom = np.zeros(N)
    condensed.shift_tail(plan, bnom)
    np.testing.assert_array_equal(bnom, np.append(plan[1:], 0.0))
    args = (P, x0, bnom, 0.2, np.zeros((N + 1, 6)), np.zeros((N, 6, 6)), np.zeros((N, 6)))
    o1, o2 = _both(condensed.linearise_ltv, *args)
    _same(o1, o2)
    _, (_, _, _, _, xnom, A, B) = o1
    G = np.zeros((N, 6, N))
    HGG = np.zeros((N, N))
    H = np.zeros((N, N), order="F")
    c, xl, xu = np.zeros(N), np.zeros(N), np.zeros(N)
    qidx, qw = np.array([4, 3]), np.array([1.0, 10.0])
    _same(*_both(condensed.build_qp, P, A, B, G, HGG, xnom, bnom, True, qidx, qw, 150.0, 0.5, H, c, xl, xu, True))
    condensed.build_qp(P, A, B, G, HGG, xnom, bnom, True, qidx, qw, 150.0, 0.5, H, c, xl, xu, True)
    # the model's generated recursion is the dense one in the same order, bit for bit: each entry
    # the sum over the Jacobian's row in ascending columns (its structural zeros add nothing)
    Gd = np.zeros((N, 6, N))
    Gd[0, :, 0] = B[0]
    for i in range(1, N):
        for j in range(i):
            for r in range(6):
                s = 0.0
                for t in range(6):
                    s += A[i, r, t] * Gd[i - 1, t, j]
                Gd[i, r, j] = s
        Gd[i, :, i] = B[i]
    np.testing.assert_array_equal(G, Gd)
    Q = np.diag([0, 0, 0, 10.0, 1.0, 0])
    Gs = Gd.transpose(0, 2, 1)  # (N, N, 6): stage, move, state
    Hd = sum(Gs[i] @ Q @ Gs[i].T for i in range(N)) + 150.0 * np.eye(N)
    cd = sum(Gs[i] @ Q @ xnom[i + 1] for i in range(N)) + 150.0 * bnom
    np.testing.assert_allclose(H, Hd, rtol=1e-12)
    np.testing.assert_allclose(c, cd, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(xl, -0.5 - bnom)
    np.testing.assert_allclose(xu, 0.5 - bnom)


@pytest.mark.parametrize("N", [1, 2, 7, 8, 9, 17, 30, 31])
def test_gamma_q_gamma_two_stages_a_pass_is_one_stage_a_pass_bit_for_bit(N):
    """The LTV's Gamma'QGamma (two stages per pass over a row of H, each row's loop from a multiple
    of 8) against the plain order, one stage at a time, each entry summed over the stages in
    ascending order: the same bits (the signs of zeros too) in the upper triangle, for odd and even
    horizons below, at and past a multiple of 8 (compiled, and the kernel's Python)."""
    rng = np.random.default_rng(N)
    G = rng.standard_normal((N, 7, N))
    for i in range(N):
        G[i, :, i + 1 :] = 0.0
    q0, q1, w0, w1 = 4, 3, 0.7, 13.0
    want = np.zeros((N, N))
    for i in range(N):
        for a in range(i + 1):
            for b in range(a, i + 1):
                want[a, b] += (w0 * G[i, q0, a]) * G[i, q0, b] + (w1 * G[i, q1, a]) * G[i, q1, b]
    for fn in (condensed._hgg_two, condensed._hgg_two.py_func):
        S = np.zeros((N, N))
        fn(G, q0, q1, w0, w1, S, N)
        upper = np.triu_indices(N)
        np.testing.assert_array_equal(S[upper], want[upper])
        np.testing.assert_array_equal(np.signbit(S[upper]), np.signbit(want[upper]))


def test_ekf_kernels_match_python(P):
    rng = np.random.default_rng(2)
    M = rng.normal(size=(6, 6))
    Pm = M @ M.T + np.eye(6)
    Qn = np.diag(rng.uniform(1e-6, 1e-3, 6))
    x = np.array([1.4, 0.1, 0.0, 0.2, 3.0, 1e-4])
    _same(
        *_both(
            ekf.predict_vehicle, P, x, 0.2, 0.2, Pm, Qn, np.zeros((6, 6)), np.zeros(6), np.zeros(6), np.zeros((6, 6))
        )
    )
    H = rng.normal(size=(2, 6))
    R = np.array([[0.01, 0.002], [0.002, 0.02]])
    o1, o2 = _both(
        algebra.kf_update,
        x,
        Pm,
        H,
        R,
        np.array([0.3, -0.1]),
        np.zeros(2),
        np.zeros((6, 2)),
        np.zeros((2, 2)),
        np.zeros((6, 2)),
        np.zeros((6, 6)),
        np.zeros((6, 6)),
        0.0,
        np.zeros(1),
    )
    _same(o1, o2)
    assert o1[0] == 0
    # a non-SPD innovation covariance is refused, the estimate untouched
    xb = x.copy()
    ok = algebra.kf_update(
        xb,
        -np.eye(6),
        H,
        np.zeros((2, 2)),
        np.array([0.3, -0.1]),
        np.zeros(2),
        np.zeros((6, 2)),
        np.zeros((2, 2)),
        np.zeros((6, 2)),
        np.zeros((6, 6)),
        np.zeros((6, 6)),
        0.0,
        np.zeros(1),
    )
    assert ok == 3
    np.testing.assert_array_equal(xb, x)


def test_closed_loop_allocates_nothing_per_step():
    """tracemalloc: no growth of traced Python memory over 1,000 steps after a warm-up of 200."""
    sc = scenario_from_dict(
        {
            "name": "alloc",
            "duration_s": 1200 * 0.2,
            "seed": 3,
            "initial": {"offset_m": 30.0},
            "controller": {"model": "ltv", "weights": {"mode": "state_dependent"}},
        },
        "test",
    )
    system = build(sc)
    marks = {}

    def progress(k, n):
        if k in (200, 1200):
            marks[k] = tracemalloc.get_traced_memory()[0]

    simulate(build(sc))  # compile and warm every path first
    tracemalloc.start()
    try:
        tr = simulate(system, progress=progress, progress_every=200)
    finally:
        tracemalloc.stop()
    assert tr.n == 1200 and set(marks) == {200, 1200}
    growth = marks[1200] - marks[200]
    assert growth <= 512, f"traced memory grew by {growth} bytes over 1,000 steps"
    assert math.isfinite(tr.state[-1, 4])


def test_pure_python_path_gives_the_same_run(tmp_path):
    """The same scenario with AUVSIM_NUMBA=0 (interpreted kernels) and compiled: same numbers."""
    import os
    import subprocess
    import sys

    import h5py

    scen = tmp_path / "s.yaml"
    scen.write_text(
        "name: purepy\nduration_s: 4\nseed: 9\ninitial: {offset_m: 30}\n"
        "controller: {model: ltv, horizon_steps: 10, weights: {mode: state_dependent}}\n"
    )
    outs = {}
    for flag in ("0", "1"):
        out = tmp_path / f"r{flag}.h5"
        env = dict(os.environ, AUVSIM_NUMBA=flag)
        res = subprocess.run(
            [sys.executable, "-m", "auvsim", "run", str(scen), "-o", str(out), "-q"],
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert res.returncode == 0, res.stderr
        with h5py.File(out) as f:
            outs[flag] = {
                k: f[k][()] for k in ("plant/state", "control/beta_rad", "estimate/state", "estimate/covariance_diag")
            }
    for k in outs["0"]:
        np.testing.assert_allclose(outs["0"][k], outs["1"][k], rtol=1e-9, atol=1e-12, err_msg=k)


def test_compiled_stop_check_agrees_with_check_state():
    """auvsim.loop.between_steps.state_ok (the loop's compiled path) is true exactly where
    loop.check_state finds no reason to stop, also on each limit and just past it."""
    import math

    from auvsim.loop.between_steps import state_ok
    from auvsim.loop.simulate import SANE, STALL_SPEED_MPS, check_state
    from auvsim.vehicle.state import IK, IQ, ITH, IU, IW

    limits = (SANE["u_max_mps"], SANE["w_max_mps"], SANE["q_max_radps"], SANE["kappa_max_m"], STALL_SPEED_MPS)
    base = np.zeros(9)
    base[IU] = 1.5
    states = [base]
    for i, vals in (
        (IU, [STALL_SPEED_MPS, np.nextafter(STALL_SPEED_MPS, 0), 20.0, np.nextafter(20.0, 30), -1.0]),
        (IW, [20.0, -20.0, np.nextafter(20.0, 30)]),
        (IQ, [20.0, np.nextafter(-20.0, -30)]),
        (ITH, [math.pi, np.nextafter(math.pi, 4), -math.pi]),
        (IK, [-50.0, np.nextafter(-50.0, 0), 1e5, 1e6]),
        (7, [math.nan, math.inf]),
    ):
        for v in vals:
            z = base.copy()
            z[i] = v
            states.append(z)
    for z in states:
        assert state_ok(z, 50.0, *limits) == (check_state(z, 50.0) is None), z


@pytest.mark.skipif(not COMPILED, reason="numba is not installed or AUVSIM_NUMBA=0")
def test_cache_is_warm_tells_a_cold_cache(tmp_path, monkeypatch):
    """``cache_is_warm`` (behind the CLI's "compiling the kernels" line) on a real disk cache: a
    kernel never compiled is cold, then warm in this process, then warm for a new dispatcher of
    the same function, which loads it from the cache and does not compile."""
    import numba.core.config

    from auvsim.core.jit import cache_is_warm, kernel

    monkeypatch.setattr(numba.core.config, "CACHE_DIR", str(tmp_path))

    def twice(x):
        return 2.0 * x

    first = kernel(twice)
    assert cache_is_warm(first) is False
    assert first(1.5) == 3.0
    assert cache_is_warm(first) is True
    assert list(tmp_path.rglob("*twice*.nbi"))  # the index is in the cache folder given
    again = kernel(twice)
    assert cache_is_warm(again) is True
    assert again(2.0) == 4.0
    assert again.stats.cache_hits and not again.stats.cache_misses
