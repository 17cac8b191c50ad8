"""Run files follow CF 1.8 and open flat in xarray (issue 23, item 2): the IOOS compliance-checker
(a test extra) reports no error and no warning on a fresh run file, and ``xarray.open_dataset``
shows the state by component, the input, the altitude, the estimate and the solver time as
separate variables with one unit each."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("cf")
    text = (
        (ROOT / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml")
        .read_text()
        .replace("duration_s: 250", "duration_s: 20")
    )
    (d / "s.yaml").write_text(text)
    res = subprocess.run(
        [sys.executable, "-m", "auvsim", "run", "s.yaml", "-o", "r.h5", "-q"],
        cwd=d,
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stderr
    return d / "r.h5"


def test_the_compliance_checker_reports_nothing(run_file, tmp_path):
    pytest.importorskip("compliance_checker")
    nc = tmp_path / "r.nc"  # the checker picks its reader by the suffix
    shutil.copy(run_file, nc)
    exe = Path(sys.executable).with_name("compliance-checker")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "compliance_checker"]
    res = subprocess.run([*cmd, "--test=cf:1.8", str(nc)], capture_output=True, text=True, stdin=subprocess.DEVNULL)
    out = res.stdout + res.stderr
    assert "All tests passed!" in out, out
    assert "Errors" not in out and "Warnings" not in out, out


def test_xarray_opens_the_run_flat_with_units(run_file):
    xr = pytest.importorskip("xarray")
    with xr.open_dataset(run_file, engine="h5netcdf") as ds:
        for name, unit in (
            ("u", "m/s"),
            ("w", "m/s"),
            ("q", "rad/s"),
            ("theta", "rad"),
            ("kappa", "m"),
            ("x_f", "rad/s"),
            ("estimate_theta", "rad"),
            ("estimate_kappa", "m"),
            ("beta", "rad"),
            ("altitude", "m"),
            ("solve_time", "s"),
            ("x", "m"),
            ("z", "m"),
        ):
            assert name in ds.data_vars, name
            assert ds[name].attrs["units"] == unit and ds[name].attrs["long_name"], name
            assert ds[name].dims == ("time_s",), name
        assert ds["altitude"].attrs["standard_name"] == "height_above_sea_floor"
        assert ds.attrs["Conventions"] == "CF-1.8" and ds.attrs["title"] and ds.attrs["history"] and ds.attrs["source"]
        assert str(ds["time_s"].dtype).startswith("datetime64")  # a CF time coordinate, decoded
    with xr.open_dataset(run_file, engine="h5netcdf", decode_times=False) as ds:
        assert float(ds["time_s"][1]) == pytest.approx(0.2) and ds["time_s"].attrs["units"].startswith("seconds since")


def test_open_run_still_gives_seconds(run_file):
    pytest.importorskip("xarray")
    import auvsim

    r = auvsim.open_run(run_file)
    assert float(r["time_s"][1]) == pytest.approx(0.2)
    assert "plant_state" in r and "theta" in r
