"""One vehicle path (issue 32): every vehicle model runs through kernels generated from its own
equations, and the DSRV's runs agree with the CasADi path they replaced.

``tests/data/dsrv_reference.npz`` holds DSRV closed loops recorded with the CasADi-per-step path
of auvsim 0.2 (main at 9143524) by ``python tests/test_one_path.py --record``: LTI and LTV, the
EKF's euler and rk4 discretisations, a profile floor and the truth estimator. The generated
kernels must reproduce every recorded dataset to :data:`RTOL` relative (the same CasADi
expression graph, evaluated by compiled straight-line code instead of CasADi's virtual machine),
relative to the size of each recorded quantity over the run (``|new - old| <= RTOL * max|old|`` per
state, sensor or diagonal entry): an entry crossing zero has no relative error of its own.
Measured when the generated kernels replaced the CasADi path: at most 9.4e-14.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "dsrv_reference.npz"
RTOL = 1e-9
DATASETS = (
    "state",
    "position_m",
    "floor_angle_rad",
    "measurement",
    "estimate",
    "covariance_diag",
    "beta_rad",
    "input_weight",
)
BASE = {"duration_s": 40, "vehicle": {"model": "dsrv"}, "seed": 11, "initial": {"offset_m": 30.0}}
CASES = {
    "lti_euler": {"controller": {"model": "lti", "weights": {"mode": "constant"}}},
    "ltv_euler": {"controller": {"model": "ltv", "weights": {"mode": "state_dependent"}}},
    "lti_rk4": {
        "controller": {"model": "lti", "weights": {"mode": "state_dependent"}},
        "estimator": {"kind": "ekf", "discretisation": "rk4"},
    },
    "ltv_rk4": {
        "controller": {"model": "ltv", "weights": {"mode": "constant"}},
        "estimator": {"kind": "ekf", "discretisation": "rk4"},
    },
    "ltv_profile_truth": {
        "controller": {"model": "ltv", "weights": {"mode": "state_dependent"}},
        "estimator": {"kind": "truth"},
        "seafloor": {"model": "profile", "sinusoid": {"amplitude_m": 5, "wavelength_m": 300}},
    },
}


def run_case(name: str):
    from auvsim.loop.simulate import simulate
    from auvsim.loop.system import build
    from auvsim.scenario import scenario_from_dict

    sc = scenario_from_dict({"name": f"dsrv-{name}", **BASE, **CASES[name]}, "test")
    tr = simulate(build(sc)).trimmed()
    return {d: np.asarray(getattr(tr, d), dtype=float) for d in DATASETS}


def record() -> None:
    out = {f"{c}/{d}": v for c in CASES for d, v in run_case(c).items()}
    np.savez_compressed(REFERENCE, **out)
    print(f"wrote {REFERENCE} ({REFERENCE.stat().st_size} bytes, {len(out)} arrays)")


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_dsrv_agrees_with_the_casadi_path(case):
    ref = np.load(REFERENCE)
    got = run_case(case)
    for d in DATASETS:
        want = ref[f"{case}/{d}"]
        assert got[d].shape == want.shape, (d, got[d].shape, want.shape)
        assert np.array_equal(np.isnan(got[d]), np.isnan(want)), d
        w = np.nan_to_num(want).reshape(want.shape[0], -1)
        g = np.nan_to_num(got[d]).reshape(want.shape[0], -1)
        scale = np.max(np.abs(w), axis=0)
        rel = np.max(np.abs(g - w), axis=0) / np.where(scale > 0.0, scale, 1.0)
        assert float(rel.max(initial=0.0)) <= RTOL, (d, float(rel.max()))


@pytest.mark.parametrize("name", ["remus100", "dsrv"])
def test_the_generated_sensitivity_recursion_is_the_dense_one(name):
    """The condensed QP's Gamma recursion, generated per model over its Euler Jacobian's structure,
    equals the dense recursion (each entry summed over its row, columns ascending) bit for bit, on
    the model's own Jacobians along a random rollout."""
    from auvsim.mpc.condensed import build_gamma
    from auvsim.vehicle.dynamics import Dynamics, trimmed
    from auvsim.vehicle.models import VEHICLES

    model = VEHICLES[name]
    dyn = Dynamics(model, trimmed(model, model.load("default", None)[0], 1.5), {"u": 1.5}, 20.0, 0.0)
    n, N = dyn.nx, 25
    rng = np.random.default_rng(3)
    x = np.zeros(n)
    x[0] = 1.5
    A, B = np.zeros((N, n, n)), np.zeros((N, n))
    for i in range(N):
        xi = x + rng.normal(size=n) * 0.2
        A[i], B[i] = dyn.euler_jacobians(xi, float(rng.uniform(-0.5, 0.5)), 0.2)
    G = np.zeros((N, n, N))
    build_gamma(dyn.vm, A, B, G)
    Gd = np.zeros((N, n, N))
    Gd[0, :, 0] = B[0]
    for i in range(1, N):
        for j in range(i):
            for r in range(n):
                s = 0.0
                for c in range(n):
                    s += A[i, r, c] * Gd[i - 1, c, j]
                Gd[i, r, j] = s
        Gd[i, :, i] = B[i]
    assert np.count_nonzero(A[1:] == 0.0) > 0  # a structure to exploit
    np.testing.assert_array_equal(G, Gd)


def _module_files() -> dict:
    """The files of the default vehicle's generated module in the cache (the module, numba's index
    and code files, anything else named by its key): size and modification time [ns]."""
    from auvsim.core.cachedir import cache_path
    from auvsim.core.jit import COMPILED
    from auvsim.vehicle import codegen
    from auvsim.vehicle.composed import constant_roles
    from auvsim.vehicle.models import VEHICLES

    m = VEHICLES["remus100"]
    key = codegen._key(m, codegen.parameter_leaves(m.load("default", None)[0])[1], constant_roles(m), COMPILED)
    root = cache_path("models")
    return {
        str(f.relative_to(root)): (f.stat().st_size, f.stat().st_mtime_ns)
        for f in sorted(root.rglob(f"*{key}*"))
        if f.is_file()
    }


def _run(scenario: Path, *args: str):
    import subprocess

    return subprocess.run(
        [sys.executable, "-m", "auvsim", *args, str(scenario), "-q"],
        cwd=scenario.parent,
        capture_output=True,
        text=True,
    )


def test_parameters_are_data_and_the_cache_serves_runs_and_sweep_workers(tmp_path):
    """Issue 32, item 3: after a run of the default vehicle (which compiles its generated kernels if
    the cache has none), a run with another parameter file and another length_scale, and a
    2-worker sweep over length_scale, neither add nor rewrite a file of that module in the cache
    (numba rewrites its index when it compiles, so an unchanged mtime means the cache served).
    The cache is the suite's own (the first compile is paid once per machine;
    tests/test_vehicle_recipe.py starts a model from an empty one)."""
    base = yaml.safe_load((ROOT / "scenarios" / "paper" / "fig3_lti_const_50m.yaml").read_text())
    base["duration_s"] = 2.0
    first = tmp_path / "first.yaml"
    first.write_text(yaml.safe_dump(base))
    r = _run(first, "run", "-o", str(tmp_path / "first.h5"))
    assert r.returncode == 0, r.stderr
    files = _module_files()
    assert len([f for f in files if f.endswith(".py")]) == 1, files
    assert any(f.endswith(".nbi") for f in files) and any(f.endswith(".nbc") for f in files), files

    vehicle = yaml.safe_load((ROOT / "auvsim" / "data" / "remus100.yaml").read_text())
    vehicle["mass_kg"] = 31.0
    vehicle["rudder"]["C_zow_per_rad"] = 3.3
    (tmp_path / "heavier.yaml").write_text(yaml.safe_dump(vehicle))
    second = tmp_path / "second.yaml"
    second.write_text(yaml.safe_dump({**base, "vehicle": {"file": "heavier.yaml", "length_scale": 1.3}}))
    r = _run(second, "run", "-o", str(tmp_path / "second.h5"))
    assert r.returncode == 0, r.stderr
    assert _module_files() == files

    r = _run(
        first,
        "sweep",
        "--offsets",
        "0:10:10",
        "--set",
        "vehicle.length_scale=1,1.5",
        "--workers",
        "2",
        "-o",
        str(tmp_path / "sweep.h5"),
    )
    assert r.returncode == 0, r.stderr
    assert _module_files() == files

    import h5py

    with h5py.File(tmp_path / "first.h5") as a, h5py.File(tmp_path / "second.h5") as b:
        assert not np.array_equal(a["control/beta_rad"][()], b["control/beta_rad"][()])


def test_the_cache_key_follows_the_model_source_not_its_numbers():
    """A changed parameter (file, --set, length_scale) keeps the generated module; a changed
    model source or structural value (the lift shape) makes another."""
    import dataclasses

    from auvsim.vehicle import codegen, params
    from auvsim.vehicle.models import VEHICLES

    m = VEHICLES["remus100"]
    p = params.load_vehicle("default")[0]
    key = codegen._compute_key(m, codegen.parameter_leaves(p)[1], (), True)
    for other in (params.scaled(p, 1.7), dataclasses.replace(p, m=40.0, Czo=2.5)):
        assert codegen._compute_key(m, codegen.parameter_leaves(other)[1], (), True) == key
    literal = dataclasses.replace(p, quadratic_lift_odd=False)
    assert codegen._compute_key(m, codegen.parameter_leaves(literal)[1], (), True) != key

    def rates(mm, pp, s, u):  # same name, another source
        return m.rates(mm, pp, s, u)

    assert codegen._compute_key(dataclasses.replace(m, rates=rates), codegen.parameter_leaves(p)[1], (), True) != key


if __name__ == "__main__":
    if "--record" in sys.argv:
        record()
