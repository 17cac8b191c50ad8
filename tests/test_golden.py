"""Results do not change under refactoring: today's outputs, recorded as test data, bit for bit.

``tests/data/golden.json`` holds, for the six paper scenarios, a sweep, the
pure-Python path and NMPC, the SHA-256 of every non-timing dataset of the
results files that ``auvsim run`` / ``auvsim sweep`` wrote, and every summary
figure except wall times. It was recorded with ``python tests/test_golden.py
--record`` on main before the domain split (auvsim 0.1.0) and must not be
re-recorded to make a change pass: a difference is a changed result.

Tolerances: none for the linear controllers and the pure-Python path (hashes of
the raw bytes); NMPC (IPOPT) to 1e-6 on the rudder and the summary figures,
since an interior-point solve is equal only to its own tolerance.

What is compared is what 0.1.0 wrote: datasets and figures added later are not in
the golden data. One figure changed meaning by design, listed in
:data:`REFINED`: the verdict of a converged run whose input chatters became
"converged, oscillating" (issue 11); everything else must be equal.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper"
GOLDEN = ROOT / "tests" / "data" / "golden.json"
TIMING = ("solver/solve_time_s", "step_time_s")
SWEEP_ARGS = ["--offsets", "-40:150:10", "--set", "controller.model=lti,ltv",
              "--set", "controller.weights.mode=constant,state_dependent", "--workers", "2", "-q"]
# pure-Python path (AUVSIM_NUMBA=0): short versions of two paper cases
PURE = {"fig4_ltv_const_20m": 12, "fig6_ltv_sdw_50m": 12, "fig3_lti_const_50m": 12}
NMPC_DURATION_S = 20


def _auvsim(args, env=None, cwd=None):
    res = subprocess.run([sys.executable, "-m", "auvsim", *args], capture_output=True, text=True, timeout=900,
                         env=dict(os.environ, **(env or {})), cwd=cwd, stdin=subprocess.DEVNULL)
    assert res.returncode == 0, res.stderr
    return res


def _is_timing(key: str) -> bool:
    return key.endswith("_ms") or key in ("wall_time_s",)


def _fingerprint_group(g) -> dict:
    """Hash of every non-timing dataset below ``g`` and the non-timing summary figures."""
    import h5py

    out: dict = {"datasets": {}, "summary": {}}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and name not in TIMING and not name.startswith("summary"):
            a = np.ascontiguousarray(obj[()])
            out["datasets"][name] = hashlib.sha256(a.tobytes()).hexdigest()[:20]

    g.visititems(visit)
    if "summary" in g:
        for k, v in g["summary"].attrs.items():
            if _is_timing(k):
                continue
            v = v.decode() if isinstance(v, bytes) else (v.item() if isinstance(v, np.generic) else v)
            out["summary"][k] = None if isinstance(v, float) and math.isnan(v) else v
    return out


def _scenario_with(src: Path, dest: Path, **top) -> Path:
    text = src.read_text()
    lines = text.splitlines()
    for k, v in top.items():
        lines = [f"{k}: {v}" if ln.startswith(f"{k}:") else ln for ln in lines]
    dest.write_text("\n".join(lines) + "\n")
    return dest


def paper_run(name: str, tmp: Path) -> dict:
    import h5py

    out = tmp / f"{name}.h5"
    _auvsim(["run", str(PAPER / f"{name}.yaml"), "-o", str(out), "-q"])
    with h5py.File(out) as f:
        return _fingerprint_group(f)


def pure_run(name: str, duration: float, tmp: Path) -> dict:
    import h5py

    scen = _scenario_with(PAPER / f"{name}.yaml", tmp / f"pure-{name}.yaml", duration_s=duration)
    out = tmp / f"pure-{name}.h5"
    _auvsim(["run", str(scen), "-o", str(out), "-q"], env={"AUVSIM_NUMBA": "0"})
    with h5py.File(out) as f:
        return _fingerprint_group(f)


def sweep_run(tmp: Path) -> dict:
    import h5py

    out = tmp / "sweep.h5"
    _auvsim(["sweep", str(PAPER / "fig5_ltv_const_50m.yaml"), *SWEEP_ARGS, "-o", str(out)])
    res = {}
    with h5py.File(out) as f:
        rows = f["cases"][:]
        for r in rows:
            key = r["key"].decode()
            fp = _fingerprint_group(f["cases_data"][key])
            fp["row"] = {n: (r[n].decode() if isinstance(r[n], bytes) else r[n].item()) for n in rows.dtype.names
                         if not _is_timing(n)}
            fp["row"] = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in fp["row"].items()}
            res[key] = fp
    return res


def nmpc_run(tmp: Path) -> dict:
    import h5py

    text = (PAPER / "fig5_ltv_const_50m.yaml").read_text().replace("model: ltv", "model: nmpc")
    scen = tmp / "nmpc.yaml"
    scen.write_text(text)
    scen = _scenario_with(scen, scen, duration_s=NMPC_DURATION_S)
    out = tmp / "nmpc.h5"
    _auvsim(["run", str(scen), "-o", str(out), "-q"])
    with h5py.File(out) as f:
        fp = _fingerprint_group(f)
        fp["beta"] = f["control/beta_rad"][()].tolist()
    return fp


def record(tmp: Path) -> dict:
    data = {"auvsim_version": "0.1.0", "paper": {}, "pure_python": {}}
    for p in sorted(PAPER.glob("*.yaml")):
        data["paper"][p.stem] = paper_run(p.stem, tmp)
    for name, dur in PURE.items():
        data["pure_python"][name] = pure_run(name, dur, tmp)
    data["sweep"] = sweep_run(tmp)
    data["nmpc"] = nmpc_run(tmp)
    return data


# -- the tests ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def golden():
    return json.loads(GOLDEN.read_text())


# figure -> test(0.1.0 value, value now): refinements by design (see the module docstring)
REFINED = {
    "verdict": lambda old, new: new == old or (old == "converged" and new == "converged, oscillating"),
    "verdict_rule": lambda old, new: new in (old, f"{old}; oscillating: input oscillation > 1 rad"),
}


def _same_figures(got: dict, want: dict, where: str):
    for k, v in want.items():
        same = REFINED.get(k, lambda old, new: old == new)
        assert same(v, got.get(k)), f"{where}: {k} is {got.get(k)!r}, was {v!r}"


def _compare(got: dict, want: dict, where: str):
    _same_figures(got["summary"], want["summary"], f"{where}: summary")
    for k, h in want["datasets"].items():
        assert got["datasets"].get(k) == h, f"{where}: dataset {k} differs"


@pytest.mark.parametrize("name", [p.stem for p in sorted(PAPER.glob("*.yaml"))])
def test_paper_scenarios_bit_identical(name, golden, tmp_path):
    _compare(paper_run(name, tmp_path), golden["paper"][name], name)


@pytest.mark.parametrize("name", list(PURE))
def test_pure_python_path_bit_identical(name, golden, tmp_path):
    _compare(pure_run(name, PURE[name], tmp_path), golden["pure_python"][name], f"pure-Python {name}")


def test_sweep_bit_identical(golden, tmp_path):
    got = sweep_run(tmp_path)
    want = golden["sweep"]
    assert set(got) == set(want), "the sweep's case keys differ"
    for key in want:
        _same_figures(got[key]["row"], want[key]["row"], f"sweep case {key}: row")
        _compare(got[key], want[key], f"sweep case {key}")


def test_nmpc_equal_to_ipopt_tolerance(golden, tmp_path):
    pytest.importorskip("casadi")
    got, want = nmpc_run(tmp_path), golden["nmpc"]
    np.testing.assert_allclose(got["beta"], want["beta"], rtol=0, atol=1e-6)
    for k, v in want["summary"].items():
        if k in REFINED:
            assert REFINED[k](v, got["summary"][k]), k
        elif isinstance(v, float):
            assert got["summary"][k] == pytest.approx(v, rel=1e-6, abs=1e-6), k
        else:
            assert got["summary"][k] == v, k


if __name__ == "__main__":  # pragma: no cover
    import tempfile

    if "--record" not in sys.argv:
        sys.exit("usage: python tests/test_golden.py --record   (only on the main that defines the results)")
    with tempfile.TemporaryDirectory() as d:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        GOLDEN.write_text(json.dumps(record(Path(d)), indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN}")
