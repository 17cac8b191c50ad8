"""The oscillation measure and the verdict's judged window (issue 33, docs/model.md "When a run
stops, and the verdict").

The measure counts hunting cycles: rainflow cycles of the rudder signal whose range exceeds 20 %
of beta_max and whose half-period is at most 5 s. Synthetic rudder signals at dt 0.2 s: square
waves score whatever their hold time, noise of sensor scale and manoeuvres do not. The verdict
judges the last 20 s, so doubling a converged run's duration leaves it as it was (real runs)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from auvsim.results.metrics import (
    HUNTING_HALF_PERIOD_S,
    OSCILLATION_NOISE_FLOOR,
    OSCILLATION_WINDOW_S,
    hunting_cycles,
    oscillation,
    oscillation_figures,
)

DT = 0.2
N = 500  # 100 s
BETA_MAX = 0.5
ROOT = Path(__file__).resolve().parents[1]


def square(amplitude: float, hold: int, n: int = N) -> np.ndarray:
    return np.where((np.arange(n) // hold) % 2 == 0, amplitude, -amplitude)


@pytest.mark.parametrize("amplitude", [0.1, 0.5])
@pytest.mark.parametrize("hold", [1, 2, 3, 5])
def test_a_square_wave_scores_its_whole_travel_whatever_its_hold_time(amplitude, hold):
    """Every switch of a +-a square wave is a half-cycle of range 2a, so the measure is 2a per
    switch, over the run and over its last 20 s (100 steps) alike; above the 1 rad threshold in
    every case (the least: +-0.1 held 5 steps, 3.8 rad)."""
    b = square(amplitude, hold)
    switches = np.count_nonzero(np.diff(b))
    assert oscillation(b, BETA_MAX, DT) == pytest.approx(2 * amplitude * switches)
    f = oscillation_figures(np.arange(N) * DT, b, BETA_MAX, DT, N * DT)
    last = np.count_nonzero(np.diff(b[-round(OSCILLATION_WINDOW_S / DT) :]))
    assert f["oscillation_steady_rad"] == pytest.approx(2 * amplitude * last)
    assert f["oscillation_steady_rad"] > 1.0
    assert f["oscillation_window_start_s"] == pytest.approx(80.0)


def test_white_noise_of_10_mrad_scores_nothing():
    """White noise of 10 mrad std: its largest short rainflow cycle over 100 draws of 500 steps is
    under the noise floor of 0.1 rad (the measure is exactly 0)."""
    rng = np.random.default_rng(7)
    for _ in range(100):
        assert oscillation(0.01 * rng.standard_normal(N), BETA_MAX, DT) == 0.0


@pytest.mark.parametrize(
    "name",
    ["40 s sine", "one up-down manoeuvre", "step", "step and back after 6 s", "full-up full-down in 2 s each, once"],
)
def test_manoeuvres_score_nothing(name):
    t = np.arange(N) * DT
    b = {
        "40 s sine": 0.5 * np.sin(2 * np.pi * t / 40.0),
        "one up-down manoeuvre": np.interp(t, [0, 5, 15, 25, 35, 40], [0, 0.5, 0.5, -0.5, -0.5, 0]),
        "step": np.where(t >= 50.0, 0.5, 0.0),
        "step and back after 6 s": np.where((t >= 50.0) & (t < 56.0), 0.5, 0.0),
        "full-up full-down in 2 s each, once": np.interp(t, [0, 2, 12, 14, 24, 26], [0, 0.5, 0.5, -0.5, -0.5, 0]),
    }[name]
    assert oscillation(b, BETA_MAX, DT) == 0.0
    # the same manoeuvre with the 10 mrad noise on it: still nothing
    assert oscillation(b + 0.01 * np.random.default_rng(3).standard_normal(N), BETA_MAX, DT) == 0.0


def test_the_time_scale_separates_hunting_from_manoeuvres_at_5_s():
    """A +-0.5 square wave held 25 steps (half-cycles of 5.0 s) is hunting, held 26 (5.2 s) is not;
    one of range just above the floor scores, just below it does not."""
    assert HUNTING_HALF_PERIOD_S == 5.0 and OSCILLATION_NOISE_FLOOR == 0.2
    assert oscillation(square(0.5, 25), BETA_MAX, DT) == pytest.approx(1.0 * (N / 25 - 1))
    # the rest before the first move and after the last is no part of a cycle
    rest = np.concatenate([np.zeros(100), square(0.5, 25, 250), np.zeros(150)])
    assert oscillation(rest, BETA_MAX, DT) == pytest.approx(0.5 + 9 * 1.0 + 0.5)
    assert oscillation(square(0.5, 26), BETA_MAX, DT) == 0.0
    assert oscillation(square(0.051, 1), BETA_MAX, DT) > 0.0  # range 0.102 > 0.1
    assert oscillation(square(0.049, 1), BETA_MAX, DT) == 0.0  # range 0.098


def test_a_single_fast_move_is_not_hunting_but_a_quick_doublet_is():
    """The up-down manoeuvre through 10 mrad noise: its 5 s ramp up is one rainflow half-cycle above
    the floor and not longer than 5 s, alone: not hunting (it scored 0.52 rad before the
    neighbour rule). A doublet (up and straight back down, 1 s each) turns back within 5 s:
    hunting, 1.5 rad."""
    import rainflow

    t = np.arange(N) * DT
    ramp = np.interp(t, [0, 5, 15, 25, 35, 40], [0, 0.5, 0.5, -0.5, -0.5, 0])
    ramp = ramp + 0.01 * np.random.default_rng(3).standard_normal(N)
    short = [c for c in rainflow.extract_cycles(ramp.tolist()) if c[0] > 0.1 and c[4] - c[3] <= 25]
    assert len(short) == 1 and short[0][0] == pytest.approx(0.525, abs=1e-3)
    assert oscillation(ramp, BETA_MAX, DT) == 0.0
    doublet = np.interp(t, [50, 51, 52, 53], [0, 0.5, -0.25, 0])
    assert oscillation(doublet, BETA_MAX, DT) == pytest.approx(0.5 + 0.75 + 0.25)


def test_hunting_on_a_manoeuvre_is_counted_and_the_manoeuvre_is_not():
    """Rainflow pairs the small cycles of a hunting rudder riding on a slow sweep and leaves the
    sweep a half-cycle of its own: the score is the hunting's travel alone."""
    t = np.arange(N) * DT
    slow = 0.3 * np.sin(2 * np.pi * t / 80.0)
    hunt = square(0.1, 2)
    cycles = hunting_cycles(slow + hunt, BETA_MAX, DT)
    assert cycles and all(0.15 < r < 0.25 for r, _c, _i0, _i1 in cycles)
    assert oscillation(slow + hunt, BETA_MAX, DT) == pytest.approx(oscillation(hunt, BETA_MAX, DT), rel=0.05)


def test_the_verdict_judges_the_last_20_s_only():
    """A chatter that ends 30 s before the end is a transient (reported, not judged); the same
    chatter in the last 20 s makes a converged run oscillating; independent of the run's length."""
    from auvsim.mpc.base import Status
    from auvsim.results.metrics import MetricSpec, summarise

    def summ(beta, n):
        t = np.arange(n) * DT
        x = np.zeros((n, 6))
        x[:, 0] = 1.5
        x[:, 4] = 5.0 * np.exp(-t / 5.0)
        spec = MetricSpec(DT, n * DT, 50.0, BETA_MAX, 1.0, 20.0)
        z = np.full(n, 1e-4)
        return summarise(t, x, beta, np.full(n, Status.SOLVED, dtype=np.int16), z, z, "completed", n * DT, "", spec)

    for n in (500, 1000):
        t = np.arange(n) * DT
        early = np.where(t < n * DT - 30, square(0.5, 2, n), 0.0)
        s = summ(early, n)
        assert s["verdict"] == "converged" and s["oscillation_steady_rad"] == 0.0
        assert s["oscillation_transient_rad"] > 100
        late = np.where(t >= n * DT - 20, square(0.5, 2, n), 0.0)
        s = summ(late, n)
        assert s["verdict"] == "converged, oscillating" and s["oscillation_steady_rad"] == pytest.approx(49.5, abs=1)


def test_the_issue_33_schedules_score_as_oscillation():
    """The open-loop schedules of issue 33 on the default vehicle (true state, flat floor, 100 s):
    each square wave scores (the measure before scored 0.00, 0.00, 0.00 and 174.30 rad), and the
    +-26.4 mrad chatter, under the floor, scores 0 over 50 s and 100 s alike (before: 0.69 and 1.39,
    "converged" and "converged, oscillating")."""
    sys.path.insert(0, str(ROOT / "docs" / "figures"))
    import oscillation_schedules as sched

    got = {label: s for label, s in sched.rows()}
    want = {
        "+-0.5 rad, each value held 2 steps (0.8 s period)": (0.0, 249.0, 49.0),
        "+-0.5 rad, held 3 steps": (0.0, 166.0, 33.0),
        "+-0.1 rad, held 5 steps (2 s period)": (0.0, 19.8, 3.8),
        "+-0.2 rad, switching every step": (174.3, 199.6, 39.6),
        "+-26.4 mrad, switching every step, 50 s": (0.69, 0.0, 0.0),
        "+-26.4 mrad, switching every step, 100 s": (1.39, 0.0, 0.0),
    }
    for label, (before, whole, steady) in want.items():
        s = got[label]
        assert s["before"] == pytest.approx(before, abs=0.005), label
        assert s["oscillation_rad"] == pytest.approx(whole, abs=0.005), label
        assert s["oscillation_steady_rad"] == pytest.approx(steady, abs=0.005), label
    assert got["+-26.4 mrad, switching every step, 50 s"]["verdict"] == "converged"
    assert got["+-26.4 mrad, switching every step, 100 s"]["verdict"] == "converged"


@pytest.mark.parametrize("path", ["paper/fig2_lti_const_20m", "paper/fig6_ltv_sdw_50m", "dsrv/fig5_ltv_const_50m"])
def test_doubling_a_converged_runs_duration_leaves_its_verdict(path):
    """Real runs: the scenario as it is and twice as long give the same verdict and the same steady
    oscillation (0 for these converged runs); fig. 6's transient chatter is the same in both."""
    import auvsim

    sc = auvsim.load_scenario(ROOT / "scenarios" / f"{path}.yaml")
    one = auvsim.simulate(sc).summary
    two = auvsim.simulate(auvsim.variant(sc, {"duration_s": 2 * sc.duration_s})).summary
    assert one["verdict"] in ("converged", "converged, oscillating")
    assert two["verdict"] == one["verdict"]
    assert two["oscillation_steady_rad"] == pytest.approx(one["oscillation_steady_rad"], abs=0.05)
    assert two["oscillation_window_start_s"] == pytest.approx(2 * sc.duration_s - 20.0)
    if path.endswith("fig6_ltv_sdw_50m"):
        assert one["oscillation_transient_rad"] > 100 and two["oscillation_transient_rad"] == pytest.approx(
            one["oscillation_transient_rad"], rel=0.01
        )


def test_the_report_shades_the_judged_window_on_the_rudder_panel(cli, write_scenario, tmp_path, monkeypatch):
    """A real run file: the summary it stores names the judged window (the last 20 s), and the
    report's three-panel figure shades exactly that span on the rudder panel and says so in its
    caption with the steady and transient figures."""
    import matplotlib.axes

    from auvsim.app.report import figures
    from auvsim.app.report.read import read_file
    from auvsim.results.runfile import open_results

    sched = [[round(k * DT, 10), 0.3 if k % 2 == 0 else -0.3] for k in range(0, 100)] + [[20.0, 0.0]]  # 20 s chatter
    scen = write_scenario(
        {
            "name": "judged",
            "duration_s": 60,
            "dt_s": DT,
            "seed": 0,
            "initial": {"offset_m": 0.0},
            "reference": {"altitude_m": 50.0},
            "seafloor": {"model": "flat"},
            "estimator": {"kind": "truth"},
            "controller": {"model": "open_loop", "steps": sched},
        }
    )
    h5 = tmp_path / "judged.h5"
    res = cli("run", scen, "-o", h5, "-q")
    assert res.exit_code == 0, res.stderr
    runs: list = []
    with open_results(h5) as f:
        read_file(h5, f, runs, [])
    (run,) = runs
    assert run.summary["oscillation_window_start_s"] == pytest.approx(40.0)
    assert run.summary["oscillation_steady_rad"] == 0.0 and run.summary["oscillation_transient_rad"] > 50
    spans = []
    real = matplotlib.axes.Axes.axvspan

    def axvspan(ax, lo, hi, *a, **k):
        spans.append((ax.get_ylabel(), lo, hi))
        return real(ax, lo, hi, *a, **k)

    monkeypatch.setattr(matplotlib.axes.Axes, "axvspan", axvspan)
    fig = figures.fig_three_panel([run], {run.label: "#000000"}, "t", "t")
    assert [(lo, hi) for _y, lo, hi in spans] == [(40.0, 60.0)]
    assert "40-60 s, oscillation there 0.00 rad, before it" in fig.caption
