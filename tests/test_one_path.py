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

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "dsrv_reference.npz"
RTOL = 1e-9
DATASETS = ("state", "position_m", "floor_angle_rad", "measurement", "estimate", "covariance_diag", "beta_rad",
            "input_weight")
BASE = {"duration_s": 40, "vehicle": {"model": "dsrv"}, "seed": 11, "initial": {"offset_m": 30.0}}
CASES = {
    "lti_euler": {"controller": {"model": "lti", "weights": {"mode": "constant"}}},
    "ltv_euler": {"controller": {"model": "ltv", "weights": {"mode": "state_dependent"}}},
    "lti_rk4": {"controller": {"model": "lti", "weights": {"mode": "state_dependent"}},
                "estimator": {"kind": "ekf", "discretisation": "rk4"}},
    "ltv_rk4": {"controller": {"model": "ltv", "weights": {"mode": "constant"}},
                "estimator": {"kind": "ekf", "discretisation": "rk4"}},
    "ltv_profile_truth": {"controller": {"model": "ltv", "weights": {"mode": "state_dependent"}},
                          "estimator": {"kind": "truth"},
                          "seafloor": {"model": "profile", "sinusoid": {"amplitude_m": 5, "wavelength_m": 300}}},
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


if __name__ == "__main__":
    if "--record" in sys.argv:
        record()
