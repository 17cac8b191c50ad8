"""The noise finding of docs/reproduction.md, tested on the probe that makes its table
(docs/figures/noise_finding.py, each case run once): at L = 3 the state-dependent LTV (fig. 6's
case) is smooth without noise; white altimeter noise of 1e-4 m (through the EKF) makes it hunt, a
slow sine a hundred times larger does not; the floor's low-pass noise needs a level (1e-6 rad/s
smooth, 1e-4 rad/s not); at L = 4 the paper's noise leaves it smooth.

And what the hunting is (issue 33's probe): it is confined to the steep part of the dive (from
about 34 to 40 s, the tracking error 12 to 4 m) and ends (nothing after 100 s; the verdict, judging
the last 20 s, is converged); noise only before 20 s or only after 45 s does not trigger it, the
same noise from 20 to 45 s does, all of it; it happens with the true state and a noisy floor (no
filter needed); LTI with the same weight and noise does not hunt."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from auvsim.loop.simulate import simulate
from auvsim.loop.system import build
from auvsim.results.metrics import oscillation
from auvsim.scenario import load_with_origin

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs" / "figures"))
import noise_finding as probe  # noqa: E402

FIG6 = Path(__file__).resolve().parent.parent / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml"
THRESHOLD = 1.0  # rad: metrics.oscillation_max_rad, the verdict's


@pytest.fixture(scope="module")
def probes():
    """The probe's cases (docs/figures/noise_finding.py, the docs' table), each run once: label -> figures."""
    return dict(probe.rows())


NOISY = "LTV, EKF (RK4), flat floor, altimeter noise 1e-4 m"


@pytest.mark.parametrize(
    "label, chatters",
    [
        ("LTV, EKF (RK4), flat floor, no noise", False),
        (NOISY, True),
        ("LTV, EKF (RK4), flat floor, a 0.01 Hz sine of 1e-2 m on the reading", False),
        ("LTV, true state, floor noise 1e-6 rad/s", False),
        ("LTV, true state, floor noise 1e-4 rad/s", True),
    ],
)
def test_at_three_times_the_size_noise_with_power_at_the_sampling_rate_starts_the_chatter(probes, label, chatters):
    osc = probes[label]["oscillation"]
    assert (osc > THRESHOLD) == chatters, (label, osc)


def test_at_four_times_the_size_the_papers_noise_leaves_it_smooth():
    sc = load_with_origin(FIG6).variant({"vehicle.length_scale": 4})
    assert oscillation(simulate(build(sc)).beta_rad, 0.5, 0.2) < 0.1


def test_the_chatter_is_confined_to_the_steep_dive_and_ends(probes):
    r = probes[NOISY]
    assert r["oscillation"] > 10 * THRESHOLD
    assert r["first_s"] >= 30.0 and r["last_s"] <= 45.0  # hunting from 33.6 to 40.2 s
    assert r["kappa_first_m"] <= 15.0 and r["kappa_last_m"] >= 3.0  # 12.1 to 4.0 m: the dive's steep part
    assert r["late"] == 0.0  # it ends: nothing over t >= 100 s


def test_the_noisy_run_is_judged_converged_with_its_chatter_before_the_judged_window(probes):
    r = probes[NOISY]
    assert r["verdict"] == "converged"
    assert r["oscillation"] > 10 * THRESHOLD and r["steady"] == 0.0
    assert r["last_s"] < 250.0 - 20.0  # the hunting ends before the last 20 s, the judged window


def test_a_probes_noise_is_the_same_every_time_it_is_drawn():
    hooks = [probe.white(1e-4, after_s=1.0) for _ in range(2)]
    ys = []
    for h in hooks:
        y = [np.zeros(1) for _ in range(10)]
        for j, v in enumerate(y):
            h(j, v)
        ys.append(np.concatenate(y))
    assert np.array_equal(ys[0], ys[1]) and np.all(ys[0][:5] == 0.0) and np.all(ys[0][5:] != 0.0)


def test_noise_before_or_after_the_dive_does_not_trigger_it_and_noise_during_it_does(probes):
    """Not a state the noise moves the loop into once, after which it sustains itself: the noise
    must fall in the steep part of the dive, and the hunting stops when the vehicle leaves it."""
    for label in ("  the same noise only before 20 s", "  the same noise only from 45 s on"):
        assert probes[label]["oscillation"] < 0.1, label
    whole = probes[NOISY]["oscillation"]
    for label in ("  the same noise only from 20 s on", "  the same noise only from 20 to 45 s"):
        r = probes[label]
        assert r["oscillation"] > 0.9 * whole and r["first_s"] >= 30.0 and r["last_s"] <= 45.0, label


def test_it_needs_no_filter(probes):
    """The true state with the floor's noise: the same chatter in the same window."""
    r = probes["LTV, true state, floor noise 1e-4 rad/s"]
    assert r["oscillation"] > THRESHOLD and r["first_s"] >= 30.0 and r["last_s"] <= 45.0 and r["late"] == 0.0


def test_it_is_the_ltv_linearisations(probes):
    """LTI with the same state-dependent weight and the same altimeter noise: no hunting at all."""
    assert probes["LTI, state-dependent weight, EKF (RK4), flat floor, altimeter noise 1e-4 m"]["oscillation"] == 0.0
    assert probes["LTV, EKF (RK4), flat floor, no noise"]["oscillation"] == 0.0
