"""The library API (``auvsim.load_scenario``, ``simulate``, ``run_sweep``, ``open_run``, ...) and the
netCDF-4 compatibility of the results files."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import auvsim

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper"
TIMING = ("solver/solve_time_s", "step_time_s", "solve_time")  # solve_time: the CF layer's copy
V010 = ROOT / "tests" / "data" / "run_v0.1.0.h5"
ENV = dict(os.environ, PYTHONPATH=str(ROOT))

xr = pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")


def _short(tmp_path, name="fig6_ltv_sdw_50m", duration=4):
    text = (PAPER / f"{name}.yaml").read_text()
    lines = [f"duration_s: {duration}" if ln.startswith("duration_s:") else ln for ln in text.splitlines()]
    p = tmp_path / f"{name}.yaml"
    p.write_text("\n".join(lines) + "\n")
    return p


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    """A fresh run file written by ``auvsim run`` (a real process), and its scenario."""
    tmp = tmp_path_factory.mktemp("run")
    scen = _short(tmp)
    out = tmp / "run.h5"
    res = subprocess.run(
        [sys.executable, "-m", "auvsim", "run", str(scen), "-o", str(out), "-q"],
        env=ENV,
        capture_output=True,
        text=True,
        timeout=600,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stderr
    return scen, out


def test_import_is_lazy():
    code = "import sys, auvsim; print('numpy' in sys.modules, 'h5py' in sys.modules, callable(auvsim.simulate))"
    res = subprocess.run([sys.executable, "-c", code], env=ENV, capture_output=True, text=True, timeout=120)
    assert res.stdout.split() == ["False", "False", "True"], res.stderr
    assert "simulate" in dir(auvsim)
    with pytest.raises(AttributeError):
        auvsim.no_such_name  # noqa: B018


def test_variant_validates_like_the_cli(tmp_path):
    sc = auvsim.load_scenario(_short(tmp_path))
    v = sc.variant({"controller.horizon_steps": 40})
    assert v.controller.horizon_steps == 40 and sc.controller.horizon_steps == 30
    assert auvsim.variant(v, {"duration_s": 2}).duration_s == 2
    with pytest.raises(auvsim.ScenarioError) as exc:
        sc.variant({"controller.horizon_steps": 0, "dt_s": "x", "nonsense": 1})
    probs = exc.value.problems
    assert len(probs) == 3
    assert any("controller.horizon_steps" in p for p in probs) and any("nonsense: unknown key" in p for p in probs)
    assert all(p.startswith(str(tmp_path)) for p in probs)


def test_make_scenario_from_a_mapping():
    sc = auvsim.make_scenario(
        {
            "name": "m",
            "duration_s": 2,
            "initial": {"offset_m": 3},
            "seafloor": {"model": "flat"},
            "controller": {"model": "lti", "horizon_steps": 10, "weights": {"mode": "constant"}},
        }
    )
    r = auvsim.simulate(sc)
    assert r.trajectory.n == 10 and r.summary["verdict"]
    with pytest.raises(auvsim.ScenarioError) as exc:
        auvsim.make_scenario({"name": "m", "initial": {}}, source="mine")
    assert any(p.startswith("mine: initial.offset_m") for p in exc.value.problems)
    assert any("controller" in p for p in exc.value.problems)


def test_in_process_simulate_is_bit_identical_to_auvsim_run(run_file, tmp_path):
    scen, cli_out = run_file
    result = auvsim.simulate(auvsim.load_scenario(scen))
    api_out = result.save(tmp_path / "api.h5")
    with pytest.raises(Exception, match="already exists"):
        result.save(api_out)
    names = []
    with h5py.File(cli_out) as a, h5py.File(api_out) as b:
        a.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        assert len(names) > 20
        for n in names:
            if n not in TIMING:
                assert np.array_equal(a[n][()], b[n][()], equal_nan=a[n].dtype.kind == "f"), n
        assert dict(a["summary"].attrs)["verdict"] == dict(b["summary"].attrs)["verdict"]
        assert a.attrs["scenario_yaml"] == b.attrs["scenario_yaml"] == scen.read_text()


def test_plain_xarray_opens_a_run_file(run_file):
    _scen, out = run_file
    root = xr.open_dataset(out, engine="h5netcdf", decode_times=False)  # a CF time in seconds from the run's start
    assert root["time_s"].attrs["units"] == "seconds since 1970-01-01 00:00:00" and root["time_s"].dims == ("time_s",)
    assert list(root["state_var"].values) == ["u", "w", "q", "theta", "kappa", "x_f"]
    assert list(root["position"].values) == ["x", "z"]
    plant = xr.open_dataset(out, engine="h5netcdf", group="plant")
    assert plant["state"].dims == ("time_s", "state_var")
    assert plant["position_m"].dims == ("time_s", "position")
    for name, v in plant.data_vars.items():
        assert v.attrs["units"] and v.attrs["long_name"], name
    est = xr.open_dataset(out, engine="h5netcdf", group="estimate")
    assert est["nees"].attrs["units"] == "1" and est["nees"].sizes["time_s"] == root.sizes["time_s"]
    tree = xr.open_datatree(out, engine="h5netcdf")
    assert "time_s" in tree["control"].coords
    assert tree["solver/slack"].dims == ("time_s", "slack_bound")


def test_open_run_fresh_and_0_1_0(run_file):
    _scen, out = run_file
    for path in (out, V010):
        ds = auvsim.open_run(path)
        assert ds["plant_state"].dims == ("time_s", "state_var")
        assert ds["control_beta_rad"].attrs["units"] == "rad"
        assert ds["plant_altitude_m"].attrs["long_name"]
        assert list(ds["state_var"].values) == ["u", "w", "q", "theta", "kappa", "x_f"]
        assert ds.attrs["summary.verdict"] and ds.attrs["kind"] == "run"
        assert float(ds["time_s"][1] - ds["time_s"][0]) == pytest.approx(0.2)
    assert "estimate_nees" not in auvsim.open_run(V010)


def test_sweep_returns_a_dataframe_and_cases(tmp_path):
    sc = auvsim.load_scenario(_short(tmp_path, "fig5_ltv_const_50m", duration=3))
    out = tmp_path / "sweep.h5"
    df = auvsim.run_sweep(sc, offsets=[10, 30], set={"controller.model": ["lti", "ltv"]}, workers=1, output=out)
    assert len(df) == 4 and df.attrs["path"] == str(out)
    assert set(df["controller.model"]) == {"lti", "ltv"} and set(df["initial.offset_m"]) == {10.0, 30.0}
    assert "verdict" in df and "settling_time_s" in df
    cases, data = auvsim.open_sweep(out)
    assert list(cases.index) == list(df.index) and len(data) == 4
    key = data.keys()[0]
    ds = data[key]
    assert ds["plant_state"].dims == ("time_s", "state_var") and ds.attrs["summary.verdict"]
    plain = xr.open_dataset(out, engine="h5netcdf", group=f"cases_data/{key}/control")
    assert plain["beta_rad"].attrs["units"] == "rad"
    from auvsim.results.runfile import ResultsError

    with pytest.raises(ResultsError, match="not a run file"):
        auvsim.open_run(out)


# -- schemas, validate ------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["scenario", "vehicle"])
def test_shipped_schemas_are_up_to_date(kind):
    import json

    shipped = json.loads((ROOT / "schemas" / f"{kind}.schema.json").read_text())
    assert shipped == auvsim.json_schema(kind), f"regenerate: auvsim schema {kind} > schemas/{kind}.schema.json"
    res = subprocess.run(
        [sys.executable, "-m", "auvsim", "schema", kind], env=ENV, capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0 and json.loads(res.stdout) == shipped


def test_every_shipped_scenario_names_the_schema():
    import os.path

    for p in sorted((ROOT / "scenarios").rglob("*.yaml")):
        first = p.read_text().splitlines()[0]
        rel = os.path.relpath(ROOT / "schemas" / "scenario.schema.json", p.parent)
        assert first == f"# yaml-language-server: $schema={rel}", p
        assert (p.parent / rel).is_file()


def test_schema_validates_the_paper_scenarios():
    jsonschema = pytest.importorskip("jsonschema")
    import yaml

    schema = auvsim.json_schema("scenario")
    for p in sorted(PAPER.glob("*.yaml")):
        jsonschema.validate(yaml.safe_load(p.read_text()), schema)


def test_validate_command(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\ninitial: {offset_m: -60}\ncontroller: {model: foo}\ndt_s: -1\n")
    badv = tmp_path / "veh.yaml"
    badv.write_text("name: v\nmass_kg: -1\n")
    good = [str(p) for p in sorted(PAPER.glob("*.yaml"))] + [str(ROOT / "auvsim" / "data" / "remus100.yaml")]

    def run(*a):
        return subprocess.run(
            [sys.executable, "-m", "auvsim", "validate", *a],
            env=ENV,  # noqa: E731
            capture_output=True,
            text=True,
            timeout=300,
        )

    res = run(*good)
    assert res.returncode == 0, res.stderr
    assert "valid vehicle file" in res.stdout and res.stdout.count("valid scenario file") == len(good) - 1
    res = run(str(bad), str(badv), good[0])
    assert res.returncode == 2
    for msg in ("dt_s:", "controller.model:", "initial.offset_m:", "veh.yaml: mass_kg:", "veh.yaml: rudder: missing"):
        assert msg in res.stderr, msg


def test_help_lists_the_commands_and_completion():
    res = subprocess.run(
        [sys.executable, "-m", "auvsim", "--help"], env=ENV, capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0
    for word in ("run", "sweep", "report", "schema", "validate", "--install-completion", "--show-completion"):
        assert word in res.stdout, word


# -- issue 23, item 4: the API frictions, one test each ------------------------------------------
def test_simulate_takes_a_path_as_run_sweep_does(tmp_path):
    import auvsim

    r = auvsim.simulate(ROOT / "scenarios" / "dsrv" / "step_response.yaml")
    assert r.trajectory.n == 400 and r.trajectory.end_reason == "completed"
    assert auvsim.simulate(str(ROOT / "scenarios" / "dsrv" / "step_response.yaml")).trajectory.n == 400


def test_a_nested_variant_merges_into_the_block():
    import auvsim

    sc = auvsim.load_scenario(ROOT / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml")
    v = sc.variant({"controller": {"horizon_steps": 12, "weights": {"Pc": 10.0}}})
    assert v.controller.horizon_steps == 12 and v.controller.model == "ltv"
    assert v.controller.weights.Pc == 10.0 and v.controller.weights.mode == "state_dependent"


def test_the_api_names_its_own_overwrite_argument(tmp_path):
    import auvsim

    sc = auvsim.make_scenario(
        {
            "name": "x",
            "duration_s": 1,
            "initial": {"offset_m": 1.0},
            "controller": {"model": "lti", "weights": {"mode": "constant"}},
        }
    )
    r = auvsim.simulate(sc)
    r.save(tmp_path / "r.h5")
    with pytest.raises(Exception, match=r"use overwrite=True to overwrite") as ei:
        r.save(tmp_path / "r.h5")
    assert "--force" not in str(ei.value)
    out = tmp_path / "s.h5"
    out.write_bytes(b"")
    with pytest.raises(Exception, match=r"overwrite=True to start again") as ei:
        auvsim.run_sweep(sc, offsets=[0.0], workers=1, output=out)
    assert "--force" not in str(ei.value)


@pytest.mark.parametrize(
    "data, key, near",
    [
        (
            {"controller": {"model": "ltv", "horizon_step": 10, "weights": {"mode": "constant"}}},
            "controller.horizon_step",
            "horizon_steps",
        ),
        ({"controller": {"model": "ltv", "weights": {"mode": "constant", "Pcc": 1.0}}}, "controller.weights.Pcc", "Pc"),
        ({"seafloor": {"model": "flat", "tua_s": 3.0}}, "seafloor.tua_s", "tau_s"),
        ({"durations_s": 3.0}, "durations_s", "duration_s"),
        ({"estimator": {"kind": "ekf", "process_std": {"thetaa": 1e-4}}}, "estimator.process_std.thetaa", "theta"),
    ],
)
def test_an_unknown_key_gets_the_nearest_valid_key(data, key, near):
    import auvsim

    base = {"name": "x", "initial": {"offset_m": 1.0}, "controller": {"model": "lti", "weights": {"mode": "constant"}}}
    with pytest.raises(auvsim.ScenarioError) as ei:
        auvsim.make_scenario({**base, **data})
    assert f"<scenario>: {key}: unknown key; did you mean {near!r}?" in ei.value.problems


@pytest.mark.parametrize(
    "data, key, words",
    [
        (
            {"seafloor": {"model": "filtered_noise", "tau_s": "20s"}},
            "seafloor.tau_s",
            "the key is in seconds: write the number alone (20)",
        ),
        ({"dt_s": "0.2 s"}, "dt_s", "write the number alone (0.2)"),
        (
            {"controller": {"model": "lti", "beta_max_rad": 30, "weights": {"mode": "constant"}}},
            "controller.beta_max_rad",
            "the key is in radians: 30 deg is 0.5236 rad",
        ),
        ({"duration_s": -5.0}, "duration_s", "(the key is in seconds)"),
    ],
)
def test_a_value_in_the_wrong_unit_says_the_keys_unit(data, key, words):
    import auvsim

    base = {"name": "x", "initial": {"offset_m": 1.0}, "controller": {"model": "lti", "weights": {"mode": "constant"}}}
    with pytest.raises(auvsim.ScenarioError) as ei:
        auvsim.make_scenario({**base, **data})
    (p,) = [p for p in ei.value.problems if p.startswith(f"<scenario>: {key}:")]
    assert words in p, p
