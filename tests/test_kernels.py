"""The compiled kernels against their own uncompiled code, and the hot loop's memory.

Tolerance: the compiled and the interpreted path run the same IEEE operations in
the same order (no fastmath), so they agree to a few ulps; we allow 1e-12 relative.
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from auvsim import kernels as K
from auvsim.loop import build, simulate
from auvsim.plant import floor_kernel_args
from auvsim.scenario import scenario_from_dict
from auvsim.seafloor import SinusoidFloor, TableFloor
from auvsim.vehicle import Dynamics, load_vehicle, trim_propeller

pytestmark = pytest.mark.skipif(not K.COMPILED, reason="numba not installed: only the pure-Python path exists")

RTOL = 1e-12


@pytest.fixture(scope="module")
def P():
    p, _ = load_vehicle("default")
    return Dynamics(p, trim_propeller(p, 1.5), 20.0, 5e-4).P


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
    xs, bs = _states(20)
    for x, b in zip(xs, bs):
        jr = np.zeros((3, 4))
        _same(*_both(K.f_cont, P, x, b, 0.3, np.zeros(6), jr))
        _same(*_both(K.jac_cont, P, x, b, np.zeros((6, 6)), np.zeros(6), jr))
        _same(*_both(K.euler_step_jac, P, x, b, 0.2, np.zeros(6), np.zeros((6, 6)), np.zeros(6), jr))


def test_fused_euler_step_jac_equals_separate_kernels(P):
    xs, bs = _states(10, seed=3)
    jr = np.zeros((3, 4))
    for x, b in zip(xs, bs):
        out, A, B = np.zeros(6), np.zeros((6, 6)), np.zeros(6)
        K.euler_step_jac(P, x, b, 0.2, out, A, B, jr)
        out2, A2, B2 = np.zeros(6), np.zeros((6, 6)), np.zeros(6)
        K.euler_step(P, x, b, 0.2, out2, jr)
        K.euler_jac(P, x, b, 0.2, A2, B2, jr)
        np.testing.assert_allclose(out, out2, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(A, A2, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(B, B2, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("floor", ["noise", "sinusoid", "table"])
def test_plant_step_matches_python(P, floor):
    if floor == "noise":
        kind, fp = 0, np.zeros(1)
    elif floor == "sinusoid":
        kind, fp = floor_kernel_args(SinusoidFloor(5.0, 200.0))
    else:
        d = np.linspace(0, 400, 9)
        kind, fp = floor_kernel_args(TableFloor(d, 3.0 * np.sin(d / 60.0)))
    z = np.array([1.5, 0.1, -0.05, 0.2, 10.0, 2e-4, 37.0, 60.0, 0.01])
    _same(*_both(K.plant_step, P, z, 0.3, 0.7, 0.2, 10, kind, fp, np.zeros((7, 9)), np.zeros((3, 4))))


def test_spline_derivatives_match_scipy():
    d = np.linspace(0, 400, 9)
    tf = TableFloor(d, 3.0 * np.sin(d / 60.0))
    _, fp = floor_kernel_args(tf)
    for X in (-10.0, 0.0, 13.7, 199.9, 250.0, 400.0, 450.0):
        _, h1, h2 = tf._eval(X)
        g1, g2 = K.spline_d12(fp, X)
        assert g1 == pytest.approx(h1, rel=1e-12, abs=1e-14)
        assert g2 == pytest.approx(h2, rel=1e-12, abs=1e-14)


def test_mpc_kernels_match_python_and_dense_recursion(P):
    N = 12
    rng = np.random.default_rng(5)
    plan = rng.uniform(-0.5, 0.5, N)
    x0 = np.array([1.5, 0.05, -0.1, -0.3, 20.0, 1e-4])
    bnom = np.zeros(N)
    K.shift_tail(plan, bnom)
    np.testing.assert_array_equal(bnom, np.append(plan[1:], 0.0))
    args = (P, x0, bnom, 0.2, np.zeros((N + 1, 6)), np.zeros((N, 6, 6)), np.zeros((N, 6)), np.zeros((3, 4)))
    o1, o2 = _both(K.linearise_ltv, *args)
    _same(o1, o2)
    _, (_, _, _, _, xnom, A, B, _) = o1
    G = np.zeros((N, 6, N))
    HGG = np.zeros((N, N))
    H = np.zeros((N, N), order="F")
    c, xl, xu = np.zeros(N), np.zeros(N), np.zeros(N)
    _same(*_both(K.build_qp, A, B, G, HGG, xnom, bnom, True, 10.0, 150.0, 0.5, H, c, xl, xu, True))
    K.build_qp(A, B, G, HGG, xnom, bnom, True, 10.0, 150.0, 0.5, H, c, xl, xu, True)
    # the sparse recursion equals the dense one
    Gd = np.zeros((N, 6, N))
    Gd[0, :, 0] = B[0]
    for i in range(1, N):
        Gd[i] = A[i] @ Gd[i - 1]
        Gd[i, :, i] = B[i]
    np.testing.assert_allclose(G, Gd, rtol=1e-13, atol=1e-15)
    Q = np.diag([0, 0, 0, 10.0, 1.0, 0])
    Gs = Gd.transpose(0, 2, 1)  # (N, N, 6): stage, move, state
    Hd = sum(Gs[i] @ Q @ Gs[i].T for i in range(N)) + 150.0 * np.eye(N)
    cd = sum(Gs[i] @ Q @ xnom[i + 1] for i in range(N)) + 150.0 * bnom
    np.testing.assert_allclose(H, Hd, rtol=1e-12)
    np.testing.assert_allclose(c, cd, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(xl, -0.5 - bnom)
    np.testing.assert_allclose(xu, 0.5 - bnom)


def test_ekf_kernels_match_python(P):
    rng = np.random.default_rng(2)
    M = rng.normal(size=(6, 6))
    Pm = M @ M.T + np.eye(6)
    Qn = np.diag(rng.uniform(1e-6, 1e-3, 6))
    x = np.array([1.4, 0.1, 0.0, 0.2, 3.0, 1e-4])
    _same(*_both(K.ekf_predict_vehicle, P, x, 0.2, 0.2, Pm, Qn, np.zeros((6, 6)), np.zeros(6), np.zeros(6),
                 np.zeros((6, 6)), np.zeros((3, 4))))
    H = rng.normal(size=(2, 6))
    R = np.array([[0.01, 0.002], [0.002, 0.02]])
    o1, o2 = _both(K.kf_update, x, Pm, H, R, np.array([0.3, -0.1]), np.zeros(2), np.zeros((6, 2)), np.zeros((2, 2)),
                   np.zeros((6, 2)), np.zeros((6, 6)), np.zeros((6, 6)), 0.0)
    _same(o1, o2)
    assert o1[0] == 0
    # a non-SPD innovation covariance is refused, the estimate untouched
    xb = x.copy()
    ok = K.kf_update(xb, -np.eye(6), H, np.zeros((2, 2)), np.array([0.3, -0.1]), np.zeros(2), np.zeros((6, 2)),
                     np.zeros((2, 2)), np.zeros((6, 2)), np.zeros((6, 6)), np.zeros((6, 6)), 0.0)
    assert ok == 3
    np.testing.assert_array_equal(xb, x)


def test_closed_loop_allocates_nothing_per_step():
    """tracemalloc: no growth of traced Python memory over 1,000 steps after a warm-up of 200."""
    sc = scenario_from_dict({"name": "alloc", "duration_s": 1200 * 0.2, "seed": 3, "initial": {"offset_m": 30.0},
                             "controller": {"model": "ltv", "weights": {"mode": "state_dependent"}}}, "test")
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
    scen.write_text("name: purepy\nduration_s: 4\nseed: 9\ninitial: {offset_m: 30}\n"
                    "controller: {model: ltv, horizon_steps: 10, weights: {mode: state_dependent}}\n")
    outs = {}
    for flag in ("0", "1"):
        out = tmp_path / f"r{flag}.h5"
        env = dict(os.environ, AUVSIM_NUMBA=flag)
        res = subprocess.run([sys.executable, "-m", "auvsim", "run", str(scen), "-o", str(out), "-q"], env=env,
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
        with h5py.File(out) as f:
            outs[flag] = {k: f[k][()] for k in ("plant/state", "control/beta_rad", "estimate/state",
                                                "estimate/covariance_diag")}
    for k in outs["0"]:
        np.testing.assert_allclose(outs["0"][k], outs["1"][k], rtol=1e-9, atol=1e-12, err_msg=k)
