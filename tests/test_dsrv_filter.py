"""The DSRV filter's consistency as docs/reproduction.md states it ("The DSRV's filter, as its
runs' own check reports it"), on figs. 2 and 6 with the paper's Euler filter and the RK4 one (the
table over all six scenarios is checked by tests/test_docs_tables.py under the thorough profile):
the runs' own estimator_check says inconsistent except fig. 6 with RK4; the filter is not
overconfident (in cruise its misses lie below the band, nothing is rejected); the block's mean
NEES lies in the per-step band although the check fails, so the mean does not show consistency;
and the block's NEES is small because w and q, which the plant carries no noise in, have errors
far under their variance while the other four states' are about their variance."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

import auvsim

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs" / "figures"))
import dsrv_filter  # noqa: E402

DSRV = Path(__file__).resolve().parents[1] / "scenarios" / "dsrv"
CASES = [
    ("fig2_lti_const_20m", "euler"),
    ("fig2_lti_const_20m", "rk4"),
    ("fig6_ltv_sdw_50m", "euler"),
    ("fig6_ltv_sdw_50m", "rk4"),
]


@pytest.fixture(scope="module")
def runs():
    out = {}
    for stem, disc in CASES:
        sc = auvsim.variant(auvsim.load_scenario(DSRV / f"{stem}.yaml"), {"estimator.discretisation": disc})
        res = auvsim.simulate(sc)
        tr = res.trajectory
        out[(stem, disc)] = {
            "summary": res.summary,
            "states": tr.noise_states,
            **dsrv_filter.shares(tr.time_s, tr.nees_noise_states, len(tr.noise_states), sc.metrics.transient_s),
            "per_state": dsrv_filter.per_state(tr, sc.metrics.transient_s),
        }
    return out


@pytest.mark.parametrize(
    "stem, disc, word",
    [
        ("fig2_lti_const_20m", "euler", "inconsistent"),
        ("fig2_lti_const_20m", "rk4", "inconsistent"),
        ("fig6_ltv_sdw_50m", "euler", "inconsistent"),
        ("fig6_ltv_sdw_50m", "rk4", "consistent"),
    ],
)
def test_what_the_runs_own_check_says(runs, stem, disc, word):
    check = runs[(stem, disc)]["summary"]["estimator_check"]
    assert check.split(" ")[0].rstrip(":") == word, check


def test_the_block_is_the_six_states_the_floors_noise_reaches(runs):
    for r in runs.values():
        assert r["states"] == ("w", "q", "theta", "kappa", "x_f", "theta_floor")


@pytest.mark.parametrize("key", CASES)
def test_the_filter_is_not_overconfident_its_cruise_misses_lie_below_the_band(runs, key):
    r = runs[key]
    below, _inside, above = r["cruise"]
    assert above <= 0.01 and below >= 0.15, r["cruise"]
    assert r["summary"]["measurements_rejected"] == 0


def test_the_mean_lies_in_the_per_step_band_where_the_check_fails(runs):
    """The mean NEES is no proof of consistency: fig. 2 with RK4 has its block mean inside the
    band, transient and cruise, and fails the check; the mean of a consistent filter would be 6."""
    r = runs[("fig2_lti_const_20m", "rk4")]
    lo, hi = r["band"]
    s = r["summary"]
    assert s["estimator_check"].startswith("inconsistent")
    for part in ("transient", "cruise"):
        assert lo <= s[f"nees_noise_mean_{part}"] <= hi and s[f"nees_noise_mean_{part}"] < 6 - 1


@pytest.mark.parametrize("stem", ["fig2_lti_const_20m", "fig6_ltv_sdw_50m"])
def test_w_and_q_have_errors_far_under_their_variance_the_other_four_about_it(runs, stem):
    rk4, euler = runs[(stem, "rk4")]["per_state"], runs[(stem, "euler")]["per_state"]
    assert rk4["w"] < 1e-3 and rk4["q"] < 1e-3, rk4
    assert euler["w"] < 0.1 and euler["q"] < 0.3, euler
    for s in ("theta", "kappa", "x_f", "theta_floor"):
        assert 0.5 <= rk4[s] <= 1.5, (s, rk4)
