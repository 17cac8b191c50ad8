"""The DSRV claims of docs/reproduction.md that issue 33's measure changed, on the cases of
docs/figures/dsrv_claims.py (fig. 5's DSRV scenario and seed; its whole table is checked by
tests/test_docs_tables.py under the thorough profile): with the state-dependent weight the plane
travels more than with the constant one (TV 4.8 against 1.2 rad from 50 m) and neither hunts; the
extra travel comes after settling, in cycles under the oscillation measure's noise floor (the
controller answering the altimeter's noise), not in hunting; and from 300 m the state-dependent
weight converges without hunting (it was "converged, oscillating" by the old measure) but later
than the constant one."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

import auvsim
from auvsim.results.metrics import OSCILLATION_NOISE_FLOOR

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs" / "figures"))
import dsrv_claims  # noqa: E402


def run(mode: str, offset: float, duration_s: float | None = None) -> dict:
    ch = {"controller.model": "ltv", "controller.weights.mode": mode, "initial.offset_m": offset}
    if duration_s is not None:
        ch["duration_s"] = duration_s
    sc = auvsim.variant(auvsim.load_scenario(dsrv_claims.BASE), ch)
    res = auvsim.simulate(sc)
    s = dict(res.summary)
    s["tv_after"], s["largest_after"] = dsrv_claims.after_settling(
        res.trajectory.time_s, res.trajectory.beta_rad, s["settling_time_s"]
    )
    s["floor"] = OSCILLATION_NOISE_FLOOR * sc.controller.beta_max_rad
    return s


@pytest.fixture(scope="module")
def from_50m():
    return {mode: run(mode, 50.0) for mode in ("constant", "state_dependent")}


def test_neither_weight_hunts_from_50m_though_the_state_dependent_one_travels_more(from_50m):
    c, sd = from_50m["constant"], from_50m["state_dependent"]
    for s in (c, sd):
        assert s["verdict"] == "converged" and s["oscillation_rad"] == 0.0
    assert sd["tv_beta_rad"] > 3 * c["tv_beta_rad"]  # 4.78 against 1.20 rad


def test_the_extra_travel_is_after_settling_in_cycles_under_the_noise_floor(from_50m):
    sd, c = from_50m["state_dependent"], from_50m["constant"]
    assert sd["tv_after"] > 0.9 * sd["tv_beta_rad"]  # 4.52 of 4.78 rad
    assert sd["largest_after"] < 0.7 * sd["floor"]  # 0.042 rad against 0.070
    assert c["largest_after"] < sd["largest_after"]  # 0.018 rad: P_c = 150 answers the noise less


def test_from_300m_the_state_dependent_weight_converges_smooth_and_later_than_the_constant():
    sd, c = run("state_dependent", 300.0, 1200.0), run("constant", 300.0, 1200.0)
    assert sd["verdict"] == "converged" and sd["oscillation_rad"] == 0.0  # 1.20 rad, "oscillating", before
    assert c["verdict"] == "converged" and sd["settling_time_s"] > c["settling_time_s"]  # 308.0 against 294.0 s
