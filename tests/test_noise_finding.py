"""The noise finding of docs/reproduction.md, tested: at L = 3 the state-dependent LTV (fig. 6's
case) is smooth without noise; white noise in the controller's initial state (through the
altimeter and the EKF) makes it chatter at a level of 1e-4 m, a slow perturbation a hundred times
larger does not; the floor's low-pass noise needs a level (1e-6 rad/s smooth, 1e-4 rad/s not); at
L = 4 the paper's noise leaves it smooth."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from auvsim.loop.faults import Faults
from auvsim.loop.simulate import simulate
from auvsim.loop.system import build
from auvsim.results.metrics import oscillation
from auvsim.scenario import load_with_origin

FIG6 = Path(__file__).resolve().parent.parent / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml"
THRESHOLD = 1.0  # rad: metrics.oscillation_max_rad, the verdict's


def _osc(changes: dict, reading=None) -> float:
    sc = load_with_origin(FIG6).variant({"vehicle.length_scale": 3, **changes})
    faults = None if reading is None else Faults(measurement=reading)
    tr = simulate(build(sc), faults=faults)
    return oscillation(tr.beta_rad, 0.5, 0.2)


ALTIMETER_CLEAN = {"seafloor.model": "flat", "sensors.altitude.std_m": 0.0, "estimator.discretisation": "rk4"}


def _white(level):
    rng = np.random.default_rng(0)

    def hook(j, y):
        y[0] += level * rng.standard_normal()

    return hook


def _slow(level):
    def hook(j, y):
        y[0] += level * math.sin(2 * math.pi * 0.01 * j * 0.2)

    return hook


@pytest.mark.parametrize("name, changes, reading, chatters", [
    ("no noise at all", ALTIMETER_CLEAN, None, False),
    ("white altimeter noise 1e-4 m", ALTIMETER_CLEAN, _white(1e-4), True),
    ("a 0.01 Hz sine of 1e-2 m on the reading", ALTIMETER_CLEAN, _slow(1e-2), False),
    ("floor noise 1e-6 rad/s, true state", {"estimator.kind": "truth", "seafloor.sigma_radps": 1e-6}, None, False),
    ("floor noise 1e-4 rad/s, true state", {"estimator.kind": "truth", "seafloor.sigma_radps": 1e-4}, None, True),
])
def test_at_three_times_the_size_noise_with_power_at_the_sampling_rate_starts_the_chatter(name, changes, reading,
                                                                                            chatters):
    osc = _osc(changes, reading)
    assert (osc > THRESHOLD) == chatters, (name, osc)


def test_at_four_times_the_size_the_papers_noise_leaves_it_smooth():
    sc = load_with_origin(FIG6).variant({"vehicle.length_scale": 4})
    assert oscillation(simulate(build(sc)).beta_rad, 0.5, 0.2) < 0.1
