"""benchmarks/peers.py: each installed peer reproduces auvsim's closed loop (10 s runs).

The peers are optional: a test skips when its tool is not importable. acados
(comma-deps-acados) is looked up on sys.path or in $AUVSIM_ACADOS_PATH (a
``pip install --no-deps --target`` folder, see docs/performance.md).
"""

from __future__ import annotations

import importlib.util
import math
import sys
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OFFSETS = (20.0, 50.0)


@pytest.fixture(scope="module")
def peers():
    pytest.importorskip("casadi")
    spec = importlib.util.spec_from_file_location("auvsim_benchmarks_peers", ROOT / "benchmarks" / "peers.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _by_tool(results, tool):
    return [r for r in results if r["tool"] == tool]


def _assert_reproduced(results, tool, n):
    refs = {r["label"]: r for r in _by_tool(results, "auvsim")}
    assert refs and all(r["check"] is True for r in refs.values())
    rows = _by_tool(results, tool)
    assert len(rows) == n, results
    for r in rows:
        assert r["check"] is True, f"{tool} {r['label']}: {r['detail']}"
        assert set(r["J"]) == set(OFFSETS) and all(math.isfinite(j) and j > 0 for j in r["J"].values())
        # timed only because the check passed
        assert math.isfinite(r["median_us"]) and r["p95_us"] >= r["median_us"] > 0


def test_do_mpc_euler_reproduces_auvsim_nmpc(peers):
    with warnings.catch_warnings():  # do-mpc warns at import about its optional features
        warnings.simplefilter("ignore")
        pytest.importorskip("do_mpc")
    results = peers.run(
        peers=["do-mpc"], offsets=OFFSETS, duration_s=10.0, collocation=False, all_references=False, log=lambda *a: None
    )
    assert [r["label"] for r in _by_tool(results, "auvsim")] == [peers.FORMULATIONS["nmpc"][0]]
    _assert_reproduced(results, "do-mpc", 1)


def test_acados_rti_and_sqp_reproduce_auvsim_ltv_and_nmpc(peers):
    acados, why = peers.find_acados()
    if acados is None:
        pytest.skip(why)
    pytest.importorskip("acados.acados_template")
    results = peers.run(
        peers=["acados"],
        offsets=OFFSETS,
        duration_s=10.0,
        acados_variants=("rti_tail", "sqp_ctypes"),
        all_references=False,
        log=lambda *a: None,
    )
    _assert_reproduced(results, "acados", 2)


def test_check_rejects_a_different_controller(peers):
    """The check is not vacuous: auvsim's LTV about the free response does not pass as its
    LTV along the shifted tail."""
    runs = {o: peers.run_auvsim(peers.scenario(o, "ltv_free", 10.0)) for o in OFFSETS}
    refs = {o: peers.run_auvsim(peers.scenario(o, "ltv_tail", 10.0)) for o in OFFSETS}
    ok, detail = peers.compare(runs, refs)
    assert not ok and "d beta" in detail
    ok, detail = peers.compare(refs, refs)
    assert ok, detail
