"""The L = 3 noise finding of docs/reproduction.md, probed: fig. 6's case (LTV, state-dependent
weight, 50 m) on the default vehicle scaled by 3, with white noise on the altimeter reading of
1e-4 m. When the rudder hunts (the first and last hunting cycle, the tracking error then), whether
it ends (oscillation over t >= 100 s), what triggers it (the same noise only before 20 s, only
from 20 s on, only from 20 to 45 s, only from 45 s on; a slow sine a hundred times larger), whether
the filter is needed (true state, noisy floor) and whose it is (LTI with the same weight and
noise). Prints a Markdown table; about 10 s.

    python docs/figures/noise_finding.py
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from auvsim.loop.faults import Faults
from auvsim.loop.simulate import simulate
from auvsim.loop.system import build
from auvsim.results.metrics import MetricSpec, hunting_cycles, oscillation, summarise_trajectory
from auvsim.scenario import load_with_origin

FIG6 = Path(__file__).resolve().parents[2] / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml"
DT = 0.2
BETA_MAX = 0.5
ALTIMETER_CLEAN = {"seafloor.model": "flat", "sensors.altitude.std_m": 0.0, "estimator.discretisation": "rk4"}
LATE_S = 100.0  # "after the dive": the oscillation over t >= this


def white(level: float, before_s: float = math.inf, after_s: float = 0.0):
    """A measurement hook: white noise of ``level`` m on the altimeter reading from ``after_s`` to
    ``before_s`` (seeded: a fresh hook draws the same noise)."""
    rng = np.random.default_rng(0)

    def hook(j, y):
        e = level * rng.standard_normal()
        if after_s <= j * DT < before_s:
            y[0] += e

    return hook


def sine(level: float, freq_hz: float):
    """A measurement hook: a sine of ``level`` m and ``freq_hz`` on the altimeter reading."""

    def hook(j, y):
        y[0] += level * math.sin(2 * math.pi * freq_hz * j * DT)

    return hook


TRUTH = {"estimator.kind": "truth"}
# (label, scenario changes, the measurement hook: (function, its arguments) or None): a fresh hook
# per run, so every run of a case draws the same noise
CASES = [
    ("LTV, EKF (RK4), flat floor, no noise", ALTIMETER_CLEAN, None),
    ("LTV, EKF (RK4), flat floor, altimeter noise 1e-4 m", ALTIMETER_CLEAN, (white, {"level": 1e-4})),
    ("  the same noise only before 20 s", ALTIMETER_CLEAN, (white, {"level": 1e-4, "before_s": 20.0})),
    ("  the same noise only from 20 s on", ALTIMETER_CLEAN, (white, {"level": 1e-4, "after_s": 20.0})),
    (
        "  the same noise only from 20 to 45 s",
        ALTIMETER_CLEAN,
        (white, {"level": 1e-4, "after_s": 20.0, "before_s": 45.0}),
    ),
    ("  the same noise only from 45 s on", ALTIMETER_CLEAN, (white, {"level": 1e-4, "after_s": 45.0})),
    (
        "LTV, EKF (RK4), flat floor, a 0.01 Hz sine of 1e-2 m on the reading",
        ALTIMETER_CLEAN,
        (sine, {"level": 1e-2, "freq_hz": 0.01}),
    ),
    ("LTV, true state, floor noise 1e-6 rad/s", {**TRUTH, "seafloor.sigma_radps": 1e-6}, None),
    ("LTV, true state, floor noise 1e-4 rad/s", {**TRUTH, "seafloor.sigma_radps": 1e-4}, None),
    (
        "LTI, state-dependent weight, EKF (RK4), flat floor, altimeter noise 1e-4 m",
        {**ALTIMETER_CLEAN, "controller.model": "lti"},
        (white, {"level": 1e-4}),
    ),
]


def run(changes: dict, reading=None) -> dict:
    """The figures of one case: the whole run's oscillation, after LATE_S, the hunting's first and
    last times and the tracking error there, the summary's verdict and its judged window's (the last
    20 s) oscillation."""
    sc = load_with_origin(FIG6).variant({"vehicle.length_scale": 3, **changes})
    tr = simulate(build(sc), faults=None if reading is None else Faults(measurement=reading))
    s = summarise_trajectory(tr, MetricSpec.from_scenario(sc))
    b, t, kap = tr.beta_rad, tr.time_s, tr.state[:, 4]
    cyc = hunting_cycles(b, BETA_MAX, DT)
    late = t >= LATE_S
    out = {
        "oscillation": oscillation(b, BETA_MAX, DT),
        "late": oscillation(b[late], BETA_MAX, DT),
        "steady": s["oscillation_steady_rad"],
        "verdict": s["verdict"],
        "first_s": math.nan,
        "last_s": math.nan,
        "kappa_first_m": math.nan,
        "kappa_last_m": math.nan,
    }
    if cyc:
        i0, i1 = min(c[2] for c in cyc), max(c[3] for c in cyc)
        out.update(first_s=float(t[i0]), last_s=float(t[i1]), kappa_first_m=float(kap[i0]), kappa_last_m=float(kap[i1]))
    return out


@functools.lru_cache(maxsize=1)
def rows() -> tuple[tuple[str, dict], ...]:
    """(label, figures) of every case; computed once per process (the tests and the docs' table
    check share it)."""
    return tuple((label, run(changes, None if hook is None else hook[0](**hook[1]))) for label, changes, hook in CASES)


def _f(v, fmt):
    return "-" if isinstance(v, float) and math.isnan(v) else format(v, fmt)


def main() -> None:
    print(
        "| case (fig. 6 at L = 3, 250 s) | oscillation, whole run [rad] | t >= 100 s | hunting from | to | "
        "tracking error then | last 20 s | verdict |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for label, r in rows():
        print(
            f"| {label} | {r['oscillation']:.2f} | {r['late']:.2f} | {_f(r['first_s'], '.1f')} s | "
            f"{_f(r['last_s'], '.1f')} s | {_f(r['kappa_first_m'], '.1f')} to {_f(r['kappa_last_m'], '.1f')} m | "
            f"{r['steady']:.2f} | {r['verdict']} |"
        )


if __name__ == "__main__":
    main()
