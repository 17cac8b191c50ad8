"""The HDF5 results of a run, determinism, atomic writing, and the summary metrics."""

from __future__ import annotations

import datetime as dt
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

import auvsim
from auvsim.mpc.base import Status
from auvsim.results.metrics import MetricSpec, settling_time, summarise
from auvsim.results.runfile import ResultsError, open_results

SOLVED, STATUS_NOT_RUN = Status.SOLVED, Status.NOT_RUN

VERDICTS = {"converged", "converged, oscillating", "not converged", "diverged", "collision", "stalled", "unreliable"}
STATE_COLUMNS = "u,w,q,theta,kappa,x_f"
TIMING_DATASETS = {"solver/solve_time_s", "step_time_s", "solve_time"}  # solve_time: the CF layer's copy
TIMING_SUMMARY = {f"{a}_{b}_ms" for a in ("solve_time", "step_time") for b in ("median", "p95", "max")}

REQUIRED_FILE_ATTRS = {"auvsim_version", "schema_version", "kind", "scenario_yaml", "seed", "created", "vehicle_yaml"}
REQUIRED_DATASETS = {
    "time_s": 1,
    "plant/state": 2,
    "plant/altitude_m": 1,
    "plant/position_m": 2,
    "seafloor/height_m": 1,
    "estimate/state": 2,
    "estimate/covariance_diag": 2,
    "control/beta_rad": 1,
    "control/input_weight": 1,
    "solver/status": 1,
    "solver/iterations": 1,
    "solver/solve_time_s": 1,
    "step_time_s": 1,
}
REQUIRED_SUMMARY = {"verdict", "settling_time_s", "tv_beta_rad", "qp_failures"}


def _datasets(f: h5py.File) -> dict[str, h5py.Dataset]:
    out = {}
    f.visititems(lambda name, obj: out.__setitem__(name, obj) if isinstance(obj, h5py.Dataset) else None)
    return out


def _s(v):
    return v.decode() if isinstance(v, bytes) else v


# the runs these tests read (each runs once per session; see conftest.paper_run)
RUNS = {
    "const": ("fig2", 6),  # LTI, constant weight
    "sdw": ("fig6", 6),  # LTV, state-dependent weight
    "diverged": ("fig3", None),  # full length: flips and ends early
}


@pytest.fixture(params=sorted(RUNS), ids=sorted(RUNS))
def run(request, paper_run):
    stem, dur = RUNS[request.param]
    sp, h5, _ = paper_run(stem, dur)
    return request.param, sp, h5


# -- file contents ------------------------------------------------------------------------


def test_file_attributes(run):
    _, sp, h5 = run
    raw = yaml.safe_load(sp.read_text(encoding="utf-8"))
    with h5py.File(h5, "r") as f:
        missing = REQUIRED_FILE_ATTRS - set(f.attrs)
        assert not missing, missing
        assert _s(f.attrs["auvsim_version"]) == auvsim.__version__
        assert int(f.attrs["schema_version"]) >= 1
        assert _s(f.attrs["kind"]) == "run"
        assert int(f.attrs["seed"]) == raw["seed"]
        created = dt.datetime.fromisoformat(_s(f.attrs["created"]))
        assert created.tzinfo is not None
        assert abs((dt.datetime.now(dt.UTC) - created).total_seconds()) < 3600
        from auvsim.vehicle import default_vehicle_text

        assert _s(f.attrs["vehicle_yaml"]) == default_vehicle_text()
        assert yaml.safe_load(_s(f.attrs["vehicle_yaml"]))
        from auvsim.core.numerics import platform

        assert _s(f.attrs["numerics_platform"]) == platform()  # the writer ran on this machine


def test_scenario_yaml_is_the_file_byte_for_byte(run):
    _, sp, h5 = run
    with h5py.File(h5, "r") as f:
        stored = f.attrs["scenario_yaml"]
    stored = stored.encode("utf-8") if isinstance(stored, str) else bytes(stored)
    assert stored == sp.read_bytes()


def test_required_datasets_and_shapes(run):
    _, sp, h5 = run
    with h5py.File(h5, "r") as f:
        ds = _datasets(f)
        missing = set(REQUIRED_DATASETS) - set(ds)
        assert not missing, missing
        n = f["time_s"].shape[0]
        assert n > 0
        for name, ndim in REQUIRED_DATASETS.items():
            assert ds[name].ndim == ndim, name
            assert ds[name].shape[0] == n, name
        assert f["plant/state"].shape == (n, 6)
        assert f["estimate/state"].shape == (n, 6)
        assert f["estimate/covariance_diag"].shape == (n, 6)
        assert f["plant/position_m"].shape == (n, 2)
        assert _s(f["plant/state"].attrs["columns"]) == STATE_COLUMNS
        assert _s(f["estimate/state"].attrs["columns"]) == STATE_COLUMNS
        assert np.issubdtype(f["solver/status"].dtype, np.integer)
        assert np.issubdtype(f["solver/iterations"].dtype, np.integer)


def test_every_dataset_has_units(run):
    _, _, h5 = run
    with h5py.File(h5, "r") as f:
        ds = _datasets(f)
        assert len(ds) >= len(REQUIRED_DATASETS)
        no_units = [name for name, d in ds.items() if "units" not in d.attrs or not _s(d.attrs["units"])]
        assert not no_units, no_units
        assert _s(f["time_s"].attrs["units"]) == "seconds since 1970-01-01 00:00:00"  # CF: seconds from the start
        assert _s(f["plant/altitude_m"].attrs["units"]) == "m"
        assert _s(f["control/beta_rad"].attrs["units"]) == "rad"
        assert _s(f["plant/state"].attrs["units"]).split(",")[4] == "m"


def test_summary_group(run):
    _, _, h5 = run
    with h5py.File(h5, "r") as f:
        assert isinstance(f["summary"], h5py.Group)
        attrs = {k: _s(v) for k, v in f["summary"].attrs.items()}
        assert set(attrs) >= REQUIRED_SUMMARY, REQUIRED_SUMMARY - set(attrs)
        assert attrs["verdict"] in VERDICTS
        assert int(attrs["qp_failures"]) == int(
            np.sum((f["solver/status"][:] != SOLVED) & (f["solver/status"][:] != STATUS_NOT_RUN))
        )
        beta = f["control/beta_rad"][:]
        beta = beta[np.isfinite(beta)]
        assert attrs["tv_beta_rad"] == pytest.approx(np.sum(np.abs(np.diff(beta))), rel=1e-9, abs=1e-12)


def test_time_axis(run):
    _, sp, h5 = run
    sc = yaml.safe_load(sp.read_text())
    with h5py.File(h5, "r") as f:
        t = f["time_s"][:]
    assert t[0] == 0.0
    np.testing.assert_allclose(np.diff(t), sc["dt_s"], rtol=0, atol=1e-9)
    assert len(t) <= round(sc["duration_s"] / sc["dt_s"])


def test_derived_datasets_are_consistent(run):
    _, sp, h5 = run
    ref = yaml.safe_load(sp.read_text())["reference"]["altitude_m"]
    with h5py.File(h5, "r") as f:
        x = f["plant/state"][:]
        alt = f["plant/altitude_m"][:]
        pos = f["plant/position_m"][:]
        floor = f["seafloor/height_m"][:]
    np.testing.assert_allclose(alt, x[:, 4] + ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(floor, pos[:, 1] - alt, rtol=0, atol=1e-9)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(pos))
    assert pos[0, 0] == 0.0 and pos[1, 0] > 0  # starts at x = 0 and moves forward
    # the vehicle starts at the scenario's offset above the reference
    ini = yaml.safe_load(sp.read_text())["initial"]["offset_m"]
    assert alt[0] == pytest.approx(ref + ini)


def test_beta_within_bounds(run):
    kind, sp, h5 = run
    bmax = yaml.safe_load(sp.read_text())["controller"]["beta_max_rad"]
    with h5py.File(h5, "r") as f:
        beta = f["control/beta_rad"][:]
        end = _s(f["summary"].attrs["verdict"])
    applied = beta[np.isfinite(beta)]
    assert applied.size > 0
    assert np.all(np.abs(applied) <= bmax + 1e-12)
    if end in ("converged", "converged, oscillating", "not converged"):
        assert np.all(np.isfinite(beta)), "a completed run applied a control at every step"
    else:  # only the final recorded state (where the run stopped) has no control
        assert np.all(np.isfinite(beta[:-1])) and not np.isfinite(beta[-1])


def test_input_weight(run):
    kind, sp, h5 = run
    w = yaml.safe_load(sp.read_text())["controller"]["weights"]
    with h5py.File(h5, "r") as f:
        pc = f["control/input_weight"][:]
        kh = f["estimate/state"][:, 4]
        status = f["solver/status"][:]
    ran = status == SOLVED
    assert ran.sum() >= len(status) - 1
    if w["mode"] == "state_dependent":
        np.testing.assert_allclose(pc[ran], w["a"] * kh[ran] ** 2 + w["b"], rtol=1e-12, atol=0)
        assert np.ptp(pc[ran]) > 0  # the weight really varies with the estimate
    else:
        assert np.all(pc[ran] == w["Pc"])


def test_estimate_and_covariance_are_finite(run):
    _, _, h5 = run
    with h5py.File(h5, "r") as f:
        e = f["estimate/state"][:]
        p = f["estimate/covariance_diag"][:]
        beta = f["control/beta_rad"][:]
    rows = np.isfinite(beta)
    assert np.all(np.isfinite(e[rows])) and np.all(np.isfinite(p[rows]))
    assert np.all(p[rows] >= 0)


def test_const_and_sdw_runs_are_short_paper_copies(paper_run):
    # sanity of the fixtures themselves: the shortened runs have the requested number of steps
    for key in ("const", "sdw"):
        stem, dur = RUNS[key]
        _, h5, _ = paper_run(stem, dur)
        with h5py.File(h5, "r") as f:
            assert f["time_s"].shape[0] == round(dur / 0.2)
            assert _s(f.attrs["end_reason"]) == "completed"


def test_open_results(run, tmp_path):
    _, _, h5 = run
    with open_results(h5) as f:
        assert _s(f.attrs["kind"]) == "run"
    bogus = tmp_path / "bogus.h5"
    bogus.write_bytes(b"not hdf5 at all")
    with pytest.raises(ResultsError, match="not an HDF5 file"):
        open_results(bogus)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = [1]
    with pytest.raises(ResultsError, match="not one written by auvsim"):
        open_results(foreign)
    with pytest.raises(ResultsError, match="no such file"):
        open_results(tmp_path / "missing.h5")


def test_unicode_scenario_text_round_trips(short_paper, cli, tmp_path):
    sp = short_paper("fig2", duration_s=2)
    text = "# θ ≤ π/2 — café, Meeresboden\n" + sp.read_text(encoding="utf-8")
    sp.write_text(text, encoding="utf-8")
    out = tmp_path / "u.h5"
    res = cli("run", sp, "-o", out, "-q")
    assert res.exit_code == 0, res.stderr
    with h5py.File(out, "r") as f:
        stored = f.attrs["scenario_yaml"]
    assert _s(stored).encode("utf-8") == sp.read_bytes()


def test_scenario_yaml_byte_for_byte_with_crlf(short_paper, cli, tmp_path):
    sp = short_paper("fig2", duration_s=2)
    sp.write_bytes(sp.read_bytes().replace(b"\n", b"\r\n"))
    out = tmp_path / "crlf.h5"
    res = cli("run", sp, "-o", out, "-q")
    assert res.exit_code == 0, res.stderr
    with h5py.File(out, "r") as f:
        stored = f.attrs["scenario_yaml"]
    assert _s(stored).encode("utf-8") == sp.read_bytes()


# -- the two full-length paper facts ------------------------------------------------------------


def test_fig3_lti_50m_flips_and_still_writes_its_file(paper_run):
    sp, h5, res = paper_run("fig3", None)
    with h5py.File(h5, "r") as f:
        s = {k: _s(v) for k, v in f["summary"].attrs.items()}
        n = f["time_s"].shape[0]
        theta = f["plant/state"][:, 3]
        assert _s(f.attrs["end_reason"]) == "diverged"
    assert s["verdict"] == "diverged"
    assert n < 1250 and s["end_time_s"] < 250.0
    assert abs(theta[-1]) > math.pi  # it flipped
    assert s["headed_backward"] == "yes"
    assert "diverged" in res.stdout


def test_fig4_ltv_20m_converges(paper_run):
    _, h5, res = paper_run("fig4", None)
    with h5py.File(h5, "r") as f:
        s = {k: _s(v) for k, v in f["summary"].attrs.items()}
        n = f["time_s"].shape[0]
        kappa = f["plant/state"][:, 4]
    # converged: the rudder chatters at the sampling rate on the default vehicle in the dive (tens of
    # rad of hunting travel before the judged window) and is smooth over the last 20 s (issue 33)
    assert s["verdict"] == "converged" and s["oscillation_transient_rad"] > 10 * 1.0
    assert s["oscillation_steady_rad"] == 0.0 and s["oscillation_window_start_s"] == pytest.approx(230.0)
    assert n == 1250
    assert math.isfinite(s["settling_time_s"]) and s["settling_time_s"] <= 250 - 20
    assert abs(kappa[-1]) <= 1.0
    assert "converged" in res.stdout and "not converged" not in res.stdout


# -- determinism ---------------------------------------------------------------------------------


def _content(path):
    """Every dataset (as bytes) and attribute of a file, timing figures excluded."""
    data, attrs = {}, {}
    with h5py.File(path, "r") as f:
        for name, d in _datasets(f).items():
            if name not in TIMING_DATASETS:
                a = d[()]
                data[name] = (a.dtype.str, a.shape, a.tobytes())

        def grab(name, obj):
            for k, v in obj.attrs.items():
                if (name, k) in {("/", "created"), ("/", "history")} or (name == "summary" and k in TIMING_SUMMARY):
                    continue
                if k in ("DIMENSION_LIST", "REFERENCE_LIST"):  # dimension scales: references, compared by name
                    attrs[(name, k)] = (
                        [[sc.name for sc in dim.values()] for dim in obj.dims] if k == "DIMENSION_LIST" else ""
                    )
                    continue
                attrs[(name, k)] = np.asarray(v).tobytes() if not isinstance(v, (str, bytes)) else _s(v)

        grab("/", f)
        f.visititems(grab)
    return data, attrs


def test_same_seed_same_results_bit_for_bit(short_paper, cli, tmp_path):
    sp = short_paper("fig6", duration_s=8)
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    for out in (a, b):
        res = cli("run", sp, "-o", out, "-q")
        assert res.exit_code == 0, res.stderr
    da, aa = _content(a)
    db, ab = _content(b)
    assert set(da) == set(db) and len(da) >= 12
    diff = [k for k in da if da[k] != db[k]]
    assert not diff, diff
    assert aa == ab
    assert ("summary", "verdict") in aa and ("/", "seed") in aa


def test_different_seed_different_noise(short_paper, cli, tmp_path):
    s1 = short_paper("fig6", duration_s=4, dest="s1.yaml", seed=11)
    s2 = short_paper("fig6", duration_s=4, dest="s2.yaml", seed=12)
    outs = []
    for sp in (s1, s2):
        out = sp.with_suffix(".h5")
        res = cli("run", sp, "-o", out, "-q")
        assert res.exit_code == 0, res.stderr
        outs.append(out)
    with h5py.File(outs[0], "r") as f1, h5py.File(outs[1], "r") as f2:
        assert int(f1.attrs["seed"]) == 11 and int(f2.attrs["seed"]) == 12
        y1, y2 = f1["measurement/y"][:], f2["measurement/y"][:]
        x1, x2 = f1["plant/state"][:], f2["plant/state"][:]
        # the first state is the scenario's, the same for both; the noise on it is not
        np.testing.assert_array_equal(x1[0, :5], x2[0, :5])
        assert not np.array_equal(y1, y2)
        assert np.all(y1[:, 0] != y2[:, 0])
        # the readings are the true kappa plus noise of the sensor's size (std 0.05 m)
        for y, x in ((y1, x1), (y2, x2)):
            noise = y[:, 0] - x[:, 4]
            assert 0.01 < np.std(noise) < 0.15


# -- no partial file -----------------------------------------------------------------------------


def test_failure_while_writing_leaves_no_file(short_paper, cli, tmp_path, tmp_leftovers, monkeypatch):
    import auvsim.results.runfile as results

    seen = {}

    def half_write(g, tr, summary, ref, beta_max):
        g.create_dataset("time_s", data=tr.time_s)
        seen["tmp"] = tmp_leftovers(out.parent)
        raise RuntimeError("disk on fire half-way")

    sp = short_paper("fig2", duration_s=2)
    out = tmp_path / "res" / "run.h5"
    monkeypatch.setattr(results, "write_run_group", half_write)
    res = cli("run", sp, "-o", out, "-q")
    assert res.exit_code == 1
    assert "internal error" in res.stderr and "disk on fire" in res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    # the writer did use a temporary file beside the output ...
    assert [p.name for p in seen["tmp"]] and all(p.name.startswith(".run.h5.tmp-") for p in seen["tmp"])
    # ... and removed it; nothing under the output name
    assert not out.exists()
    assert tmp_leftovers(out.parent) == []


def test_failure_while_writing_keeps_the_old_file_with_force(short_paper, cli, tmp_path, tmp_leftovers, monkeypatch):
    import auvsim.results.runfile as results

    out = tmp_path / "run.h5"
    out.write_bytes(b"previous results")

    def boom(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(results, "write_run_group", boom)
    res = cli("run", short_paper("fig2", duration_s=2), "-o", out, "--force", "-q")
    assert res.exit_code == 1
    assert out.read_bytes() == b"previous results"
    assert tmp_leftovers(tmp_path) == []


def test_os_error_while_writing_is_bad_output(short_paper, cli, tmp_path, tmp_leftovers, monkeypatch):
    import auvsim.results.runfile as results

    def full(g, *a, **k):
        g.create_dataset("time_s", data=[0.0])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(results, "write_run_group", full)
    out = tmp_path / "run.h5"
    res = cli("run", short_paper("fig2", duration_s=2), "-o", out, "-q")
    assert res.exit_code == 2
    assert str(out) in res.stderr and "No space left" in res.stderr
    assert "Traceback" not in res.stderr
    assert not out.exists() and tmp_leftovers(tmp_path) == []


@pytest.mark.parametrize(
    "exc, code", [(RuntimeError("simulation blew up"), 1), (KeyboardInterrupt(), 130)], ids=["error", "interrupt"]
)
def test_failure_during_simulation_leaves_no_file(short_paper, cli, tmp_path, tmp_leftovers, monkeypatch, exc, code):
    import auvsim.app.runner
    import auvsim.loop.simulate

    calls = []

    def dies_midway(system, progress=None, **kw):
        calls.append(system)
        raise exc

    # the runner imports the loop's simulate where it builds a scenario: patched where it lives
    monkeypatch.setattr(auvsim.loop.simulate, "simulate", dies_midway)
    out = tmp_path / "deep" / "run.h5"
    res = cli("run", short_paper("fig2", duration_s=2), "-o", out, "-q")
    assert calls, "the patched simulate was not called"
    assert res.exit_code == code
    assert "Traceback" not in res.stderr + res.stdout
    assert not out.exists()
    assert out.parent.is_dir()  # the missing directory was created before the run
    assert tmp_leftovers(out.parent) == []
    if code == 130:
        assert "nothing was written" in res.stderr
    else:
        assert "internal error" in res.stderr and "simulation blew up" in res.stderr


# -- metrics: analytic cases ---------------------------------------------------------------------


def _spec(dt=0.2, duration=None, n=100, ref=50.0, bmax=0.5, band=1.0, hold=20.0, **kw):
    return MetricSpec(dt, duration if duration is not None else n * dt, ref, bmax, band, hold, **kw)


def _summ(kappa, theta=None, beta=None, dt=0.2, status=None, end="completed", **spec_kw):
    kappa = np.asarray(kappa, float)
    n = len(kappa)
    t = np.arange(n) * dt
    x = np.zeros((n, 6))
    x[:, 0] = 1.5
    x[:, 4] = kappa
    if theta is not None:
        x[:, 3] = theta
    beta = np.zeros(n) if beta is None else np.asarray(beta, float)
    status = np.full(n, SOLVED, dtype=np.int16) if status is None else np.asarray(status, np.int16)
    times = np.full(n, 1e-4)
    spec = _spec(dt=dt, n=n, **spec_kw)
    return summarise(t, x, beta, status, times, times, end, n * dt, "", spec)


@pytest.mark.parametrize("e0, tau, band, dt", [(20.0, 10.0, 1.0, 0.2), (50.0, 7.3, 0.5, 0.2), (3.0, 1.0, 0.01, 0.05)])
def test_settling_time_of_exponential_decay(e0, tau, band, dt):
    t = np.arange(0, 20 * tau, dt)
    for sign in (1, -1):
        e = sign * e0 * np.exp(-t / tau)
        ts = settling_time(t, e, band)
        expected = tau * math.log(e0 / band)
        assert expected - 1e-9 <= ts <= expected + dt + 1e-9


def test_settling_time_edge_cases():
    t = np.arange(10) * 0.5
    assert settling_time(t, np.zeros(10), 1.0) == 0.0  # always in the band
    assert math.isnan(settling_time(t, np.full(10, 2.0), 1.0))  # never
    e = np.array([0, 0, 5, 0, 0, 0, 0, 0, 0, 3.0])
    assert math.isnan(settling_time(t, e, 1.0))  # leaves the band at the end
    e = np.array([5, 0, 0, 5, 0.5, -0.9, 0, 0, 0, 0])
    assert settling_time(t, e, 1.0) == pytest.approx(2.0)  # after the last excursion (index 3)
    assert math.isnan(settling_time(t, np.full(10, np.nan), 1.0))  # NaN is never inside the band


def test_summary_of_exponential_decay_converges():
    dt, tau, e0 = 0.2, 10.0, 20.0
    n = 1250
    kappa = e0 * np.exp(-np.arange(n) * dt / tau)
    s = _summ(kappa, dt=dt)
    assert s["verdict"] == "converged"
    assert tau * math.log(e0) - 1e-9 <= s["settling_time_s"] <= tau * math.log(e0) + dt
    assert s["final_error_m"] == pytest.approx(kappa[-1])
    assert s["iae_m_s"] == pytest.approx(np.sum(kappa) * dt)
    assert s["iae_m_s"] == pytest.approx(e0 * tau, rel=0.02)  # integral of e0 exp(-t/tau)
    assert s["min_altitude_m"] == pytest.approx(50.0 + kappa[-1])


def test_verdict_not_converged_when_never_in_band():
    s = _summ(np.full(500, 3.0), band=1.0)
    assert s["verdict"] == "not converged"
    assert math.isnan(s["settling_time_s"])


def test_verdict_not_converged_when_settling_too_late():
    n, dt = 500, 0.2  # 100 s
    kappa = np.where(np.arange(n) * dt < 90.0, 5.0, 0.0)  # settles at 90 s, hold 20 s needs <= 80 s
    s = _summ(kappa, dt=dt, hold=20.0)
    assert s["settling_time_s"] == pytest.approx(90.0)
    assert s["verdict"] == "not converged"
    s = _summ(kappa, dt=dt, hold=5.0)
    assert s["verdict"] == "converged"


def test_verdict_follows_end_reason():
    for end in ("diverged", "collision", "stalled"):
        s = _summ(np.zeros(50), end=end)
        assert s["verdict"] == end


def test_iae_and_rms_of_constant_error():
    n, dt, c = 300, 0.2, -2.5
    s = _summ(np.full(n, c), dt=dt)
    assert s["iae_m_s"] == pytest.approx(abs(c) * n * dt)
    assert s["rms_error_m"] == pytest.approx(abs(c))
    assert s["final_error_m"] == pytest.approx(c)
    assert s["min_altitude_m"] == pytest.approx(50.0 + c)


def test_total_variation_and_max_beta():
    beta = [0.0, 0.5, -0.5, 0.2, 0.2, -0.1]
    s = _summ(np.zeros(6), beta=beta)
    assert s["tv_beta_rad"] == pytest.approx(0.5 + 1.0 + 0.7 + 0.0 + 0.3)
    assert s["max_abs_beta_rad"] == pytest.approx(0.5)
    s = _summ(np.zeros(40), beta=np.sin(np.arange(40)))
    assert s["tv_beta_rad"] == pytest.approx(np.sum(np.abs(np.diff(np.sin(np.arange(40))))))
    assert _summ(np.zeros(5), beta=np.full(5, 0.3))["tv_beta_rad"] == 0.0


def test_time_at_bound():
    dt, bmax = 0.2, 0.5
    beta = np.zeros(100)
    beta[10:17] = bmax  # 7 steps at +bound
    beta[40:43] = -bmax  # 3 at -bound
    beta[60:70] = 0.49  # close, but not at the bound
    s = _summ(np.zeros(100), beta=beta, dt=dt, bmax=bmax)
    assert s["time_at_bound_s"] == pytest.approx(10 * dt)


def test_heading_backward():
    dt = 0.2
    theta = np.zeros(200)
    theta[50:80] = 2.0  # |theta| > pi/2 from t = 10 s, for 30 steps = 6 s
    theta[120:125] = -1.8  # and again for 5 steps = 1 s
    theta[150:160] = 1.5  # below pi/2: not backward
    s = _summ(np.zeros(200), theta=theta, dt=dt)
    assert s["headed_backward"] == "yes"
    assert s["backward_first_time_s"] == pytest.approx(10.0)
    assert s["backward_duration_s"] == pytest.approx(35 * dt)
    assert s["max_abs_theta_rad"] == pytest.approx(2.0)
    s = _summ(np.zeros(200), theta=np.full(200, 1.5), dt=dt)
    assert s["headed_backward"] == "no"
    assert s["backward_duration_s"] == 0.0 and math.isnan(s["backward_first_time_s"])


def test_qp_failures_count_only_steps_that_ran():
    status = np.full(20, SOLVED)
    status[[3, 7]] = -1
    status[-1] = STATUS_NOT_RUN
    s = _summ(np.zeros(20), status=status)
    assert s["qp_failures"] == 2


def test_state_bound_violation():
    n, dt = 100, 0.2
    kappa = np.zeros(n)
    kappa[10:15] = -45.0  # altitude 5 m, below a 10 m minimum by 5 m
    s = _summ(kappa, dt=dt, altitude_min_m=10.0)
    assert s["state_bound_violation_max"] == pytest.approx(5.0)
    assert s["state_bound_violation_time_s"] == pytest.approx(5 * dt)


# -- the oscillation measure and the "converged, oscillating" verdict ---------------------------------
def _smooth_and_chattering(n=1250, dt=0.2, seed=0):
    t = np.arange(n) * dt
    rng = np.random.default_rng(seed)
    sweep = np.concatenate(
        [np.linspace(0, 0.5, 50), np.linspace(0.5, -0.5, 100), np.linspace(-0.5, 0, 50), np.zeros(n - 200)]
    )  # one full-up, full-down manoeuvre
    bang = np.concatenate([np.full(50, 0.5), np.full(50, -0.5), np.zeros(n - 100)])  # bang-bang, two switches
    noisy = 0.3 * np.sin(2 * np.pi * 0.05 * t) + 2e-3 * rng.standard_normal(n)  # slow, with sensor dither
    chatter = np.where(np.arange(n) % 2 == 0, 0.5, -0.5) * (t < 40)  # sampling-rate chatter for 40 s
    return sweep, bang, noisy, chatter


def test_oscillation_is_near_zero_for_smooth_inputs_and_large_for_chatter():
    from auvsim.results.metrics import oscillation

    sweep, bang, noisy, chatter = _smooth_and_chattering()
    assert oscillation(sweep, 0.5, 0.2) == 0.0
    assert oscillation(bang, 0.5, 0.2) == 0.0  # half-cycles of 10 s: a manoeuvre's
    assert oscillation(noisy, 0.5, 0.2) == 0.0
    # 200 steps of +-0.5: 199 half-cycles of 1 rad (99 closed cycles and a half-cycle, each step's
    # move once) and the half-cycle of 0.5 rad back to 0: the rudder's whole travel
    assert oscillation(chatter, 0.5, 0.2) == pytest.approx(199 * 1.0 + 0.5)
    assert oscillation(np.array([0.0, np.nan, 0.2]), 0.5, 0.2) == 0.0  # NaN steps skipped, under the floor


@pytest.mark.parametrize("std_rad, below", [(0.01, 1e-12), (0.02, 0.5)])
def test_white_noise_on_the_rudder_stays_below_the_oscillation_threshold(std_rad, below):
    """A rudder of pure white noise (a whole paper run, 1,250 steps, the worst of 20 draws): 10 mrad
    scored 4.0 rad with the measure of issue 11 and 0.004 with issue 22's; with hunting cycles above
    20 % of beta_max, 0 (its largest short cycle: 64 mrad against the floor's 100), and 20 mrad
    under 0.5 rad."""
    from auvsim.results.metrics import oscillation

    rng = np.random.default_rng(11)
    worst = max(oscillation(std_rad * rng.standard_normal(1250), 0.5, 0.2) for _ in range(20))
    assert worst < below, worst


def test_the_chattering_ltv_input_scores_far_above_the_threshold():
    """The paper's fig. 6 on the 1.6 m vehicle (LTV, state-dependent weight, 50 m): its input
    chatters at the sampling rate; over the first 60 s it scores tens of rad, against the
    1 rad threshold."""
    from auvsim.loop.simulate import simulate
    from auvsim.loop.system import build
    from auvsim.results.metrics import oscillation
    from auvsim.scenario import load_with_origin

    sc = load_with_origin(Path(__file__).resolve().parent.parent / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml")
    sc = sc.variant({"duration_s": 60.0})
    tr = simulate(build(sc))
    assert oscillation(tr.beta_rad, 0.5, 0.2) > 20.0


def test_verdict_separates_smooth_and_oscillating_convergence():
    sweep, _, _, chatter = _smooth_and_chattering()
    kappa = 20.0 * np.exp(-np.arange(1250) * 0.2 / 10.0)
    smooth = _summ(kappa, beta=sweep)
    assert smooth["verdict"] == "converged" and smooth["oscillation_rad"] == 0.0
    # chatter in the first 40 s only: a transient, reported, and the run is not called oscillating
    burst = _summ(kappa, beta=chatter)
    assert burst["verdict"] == "converged" and burst["oscillation_transient_rad"] == pytest.approx(199.5)
    assert burst["oscillation_steady_rad"] == 0.0
    forever = np.where(np.arange(1250) % 2 == 0, 0.5, -0.5)  # chatter to the end
    osc = _summ(kappa, beta=forever)
    assert osc["verdict"] == "converged, oscillating" and osc["oscillation_steady_rad"] == pytest.approx(99.0)
    assert "input oscillation over the last 20 s > 1 rad" in osc["verdict_rule"]
    assert _summ(kappa, beta=forever, oscillation_max_rad=500.0)["verdict"] == "converged"
    # a run that does not converge is not called oscillating
    assert _summ(np.full(1250, 3.0), beta=forever)["verdict"] == "not converged"


def test_heading_backward_reads_pitch_modulo_two_pi():
    theta = np.zeros(100)
    theta[10:20] = 2 * np.pi + 0.1  # a full turn: heading forward again
    theta[30:35] = 3.0  # backward
    s = _summ(np.zeros(100), theta=theta)
    assert s["headed_backward"] == "yes" and s["backward_duration_s"] == pytest.approx(5 * 0.2)
    assert s["backward_first_time_s"] == pytest.approx(30 * 0.2)


def test_put_attrs_writes_what_h5py_writes(tmp_path):
    """The fast attribute writer (summaries) gives the same HDF5 types and values as h5py's
    ``attrs[k] = v``, for every kind of value a summary holds and for the fallbacks."""
    from auvsim.results import h5io

    values = {
        "f": 1.25,
        "nan": math.nan,
        "inf": -math.inf,
        "i": 7,
        "big": 2**40,
        "neg": -3,
        "b": True,
        "bf": False,
        "s": "converged",
        "u": "Ünïcode",
        "empty": "",
        "npf": np.float64(2.5),
        "np32": np.float32(0.5),
        "npi": np.int32(4),
        "npb": np.bool_(True),
        "list": [1.0, 2.0],
        "arr": np.arange(3.0),
        "bytes": b"raw",
    }
    with h5io.writing(tmp_path / "a.h5") as f:
        ref, fast = f.create_group("ref"), f.create_group("fast")
        for k, v in values.items():
            ref.attrs[k] = v
        fast.attrs["s"] = "an old value"  # a name already present is replaced, as by attrs[k] = v
        h5io.put_attrs(fast, values)
    with h5py.File(tmp_path / "a.h5", "r") as f:
        ref, fast = f["ref"], f["fast"]
        assert sorted(fast.attrs) == sorted(values)
        for k in values:
            a, b = ref.attrs[k], fast.attrs[k]
            assert type(a) is type(b), k
            assert np.array_equal(a, b, equal_nan=isinstance(a, float)), (k, a, b)
            assert ref.attrs.get_id(k).get_type() == fast.attrs.get_id(k).get_type(), k
            assert ref.attrs.get_id(k).shape == fast.attrs.get_id(k).shape, k
