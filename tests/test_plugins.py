"""A plug-in for every part: a controller, a sea floor, an estimator, a QP backend and a vehicle
model are one module plus one registry line each.

The five toys live in a small distribution, ``tests/plugin_dist`` (package ``auvsim_toys``, each
module ending with its ``register`` line; one entry-point line each in its ``pyproject.toml``).
In-process, importing a module registers it (nothing else in auvsim changes) and the tests run
scenario files that name them through ``auvsim run``; the results file must show the toy law,
the toy floor, the toy observer and the toy solver exactly. Installed into a fresh environment,
the distribution is discovered through its entry points by the real ``auvsim run`` and a
2-worker ``auvsim sweep``. The recipes are in docs/architecture.md.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import fresh_venv
from typer.testing import CliRunner

from auvsim import estimation, mpc, seafloor
from auvsim.app.cli import app
from auvsim.core import registry
from auvsim.mpc import backends
from auvsim.vehicle import IK, VEHICLES

DIST = Path(__file__).resolve().parent / "plugin_dist"
TOYS = {
    "controller": (mpc.CONTROLLERS, "toy_proportional"),
    "seafloor": (seafloor.FLOORS, "toy_two_waves"),
    "estimator": (estimation.ESTIMATORS, "toy_fixed_gain"),
    "qp_backend": (backends.QP_BACKENDS, "toy_box"),
    "vehicle": (VEHICLES, "toy_glider"),
}


@pytest.fixture
def plugins(monkeypatch):
    """The five toys registered in this process (importing each module runs its register line)."""
    monkeypatch.syspath_prepend(str(DIST))
    for module in TOYS:
        name = f"auvsim_toys.{module}"
        importlib.reload(sys.modules[name]) if name in sys.modules else importlib.import_module(name)
    yield
    for table, name in TOYS.values():
        del table[name]
    registry.changed()


def run(tmp_path, text: str, name: str = "toy"):
    scen = tmp_path / f"{name}.yaml"
    scen.write_text(text)
    out = tmp_path / f"{name}.h5"
    res = CliRunner().invoke(app, ["run", str(scen), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    return h5py.File(out)


SCENARIO = """name: toy
duration_s: 30
seed: 4
initial: {offset_m: 8}
seafloor: {model: toy_two_waves, amplitudes_m: [3.0, 1.0], wavelengths_m: [400.0, 90.0]}
estimator: {kind: truth}
controller: {model: toy_proportional, gain_radpm: 0.03, beta_max_rad: 0.2}
"""


def test_a_registered_controller_and_floor_run_from_a_scenario_file(plugins, tmp_path):
    with run(tmp_path, SCENARIO) as f:
        kappa = f["plant/state"][:, IK]
        beta = f["control/beta_rad"][:]
        x = f["plant/position_m"][:, 0]
        floor_angle = f["plant/floor_angle_rad"][:]
        assert f["summary"].attrs["verdict"] in ("converged", "converged, oscillating", "not converged")
    assert len(beta) == 150
    np.testing.assert_array_equal(beta, np.clip(0.03 * kappa, -0.2, 0.2))  # the toy law, exactly
    assert np.any(np.abs(beta) == 0.2) and np.any(np.abs(beta) < 0.2)  # saturated and not
    k1, k2 = 2 * np.pi / 400.0, 2 * np.pi / 90.0
    slope = 3.0 * k1 * np.cos(k1 * x) + 1.0 * k2 * np.cos(k2 * x)
    # the floor the vehicle followed: theta* integrated by RK4 from -x_f = d/dt atan(H'(X))
    np.testing.assert_allclose(floor_angle, np.arctan(slope), atol=1e-7)
    assert np.ptp(floor_angle) > 0.02  # the floor turned under the vehicle


def test_a_registered_model_is_in_the_schema_and_its_keys_are_validated(plugins, tmp_path):
    scen = tmp_path / "bad.yaml"
    scen.write_text(SCENARIO.replace("gain_radpm: 0.03", "gain_radpm: fast").replace("wavelengths_m:", "wavelength:"))
    res = CliRunner().invoke(app, ["run", str(scen), "-o", str(tmp_path / "bad.h5"), "-q"])
    assert res.exit_code == 2
    assert f"{scen}: controller.gain_radpm:" in res.output
    assert f"{scen}: seafloor.wavelength: unknown key" in res.output
    scen.write_text(SCENARIO.replace("toy_proportional", "toy_integral"))
    res = CliRunner().invoke(app, ["run", str(scen), "-o", str(tmp_path / "bad.h5"), "-q"])
    assert res.exit_code == 2 and "controller.model" in res.output and "'toy_proportional'" in res.output


def test_unregistered_models_are_unknown_again(tmp_path):
    scen = tmp_path / "toy.yaml"
    scen.write_text(SCENARIO)
    res = CliRunner().invoke(app, ["run", str(scen), "-o", str(tmp_path / "t.h5"), "-q"])
    assert res.exit_code == 2 and "seafloor.model" in res.output and "controller.model" in res.output
    assert "toy_box" not in backends.QP_BACKENDS and "toy_fixed_gain" not in estimation.ESTIMATORS


PAPER_LTI = """name: toy-qp
duration_s: 30
seed: 2
initial: {offset_m: 20}
seafloor: {model: filtered_noise}
controller: {model: lti, weights: {mode: state_dependent}, qp_solver: QP}
"""


def test_a_registered_qp_backend_solves_the_mpc_qp(plugins, tmp_path):
    """The toy active-set solver gives PIQP's plan: the same rudder to 1e-6 rad (PIQP's
    interior point stops at its tolerance), every step solved."""
    with run(tmp_path, PAPER_LTI.replace("QP", "piqp"), "piqp") as f:
        ref = f["control/beta_rad"][:]
    with run(tmp_path, PAPER_LTI.replace("QP", "toy_box"), "box") as f:
        beta, status, iters = f["control/beta_rad"][:], f["solver/status"][:], f["solver/iterations"][:]
    assert len(beta) == 150 and np.all(status == 1) and np.all(iters >= 1)
    assert np.any(np.abs(beta) == 0.5)  # the bound was active (the active set did its work)
    np.testing.assert_allclose(beta, ref, atol=1e-6)


def test_a_qp_backend_that_cannot_solve_is_a_recorded_result(plugins, tmp_path):
    text = PAPER_LTI.replace("QP", "toy_box").replace(
        "weights: {mode: state_dependent}", "weights: {mode: constant}, beta_rate_max_radps: 0.5"
    )
    with run(tmp_path, text, "rows") as f:
        assert np.all(f["solver/status"][:] == -10)  # INVALID_SETTINGS: the toy takes no constraint rows
        assert f["summary"].attrs["qp_failures"] == 150


def test_a_registered_estimator_runs_from_a_scenario_file(plugins, tmp_path):
    """Gain 1: the toy observer's tracking error is the altimeter's reading at every step; its
    covariance is its fixed diagonal; the other states follow the internal model."""
    text = SCENARIO.replace("estimator: {kind: truth}", "estimator: {kind: toy_fixed_gain, gain: 1.0, std: 0.5}")
    with run(tmp_path, text) as f:
        est, y, truth = f["estimate/state"][:], f["measurement/y"][:, 0], f["plant/state"][:]
        cov, flags, nees = f["estimate/covariance_diag"][:], f["estimate/flags"][:], f["estimate/nees"][:]
    np.testing.assert_allclose(est[:, IK], y, rtol=0, atol=1e-12)
    assert np.all(cov == 0.25) and np.all(flags == 0) and np.all(np.isfinite(nees))
    assert np.max(np.abs(est[:, 0] - truth[:, 0])) < 0.05  # surge from the model alone stays close
    with pytest.raises(AssertionError):  # ... and it is not the true state
        np.testing.assert_allclose(est[:, 1:4], truth[:, 1:4], atol=1e-9)


GLIDER = """name: glider
duration_s: 40
vehicle: {model: toy_glider}
initial: {offset_m: 6.0}
controller: {model: ltv, weights: {mode: state_dependent}}
"""


def test_a_registered_vehicle_model_runs_under_mpc_and_ekf(plugins, tmp_path):
    """The toy glider (two linear equations, its surge held at its cruise speed) tracks the
    reference under LTV MPC with the EKF: its own states in the file, its defaults applied."""
    with run(tmp_path, GLIDER, "glider") as f:
        names = [n.decode() for n in f["state_var"][()]]
        assert names == ["u", "w", "q", "theta", "kappa", "x_f", "theta_floor"]  # its pitch stiffness reads theta
        state = f["plant/state"][:]
        assert np.all(state[:, 0] == 1.0)  # u held at the model's cruise speed
        assert abs(state[0, IK]) == 6.0 and np.max(np.abs(state[-25:, IK])) < 0.5
        assert np.max(np.abs(f["control/beta_rad"][:])) <= 0.3 + 1e-12  # the model's input bound
        assert np.all(f["solver/status"][:] == 1)


def test_the_installed_distribution_is_discovered_by_the_command(tmp_path):
    """``auvsim-toys`` installed by pip into a fresh environment (which sees this one's packages,
    auvsim included, but not the toys' source folder): its entry points make the four toys
    known to ``python -m auvsim run`` and to every worker of a 2-worker ``auvsim sweep``."""
    py, _site = fresh_venv(tmp_path / "fresh")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    src = tmp_path / "src"
    import shutil

    shutil.copytree(DIST, src, ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info"))
    res = subprocess.run(
        [str(py), "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index", "-q", str(src)],
        capture_output=True,
        text=True,
        env=env,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert not any(Path(p, "auvsim_toys").exists() for p in sys.path if p)  # not importable here

    text = SCENARIO.replace("estimator: {kind: truth}", "estimator: {kind: toy_fixed_gain, gain: 1.0}")
    (tmp_path / "toy.yaml").write_text(text)
    box = PAPER_LTI.replace("QP", "toy_box").replace("filtered_noise", "toy_two_waves")
    (tmp_path / "box.yaml").write_text(box)
    cmd = [str(py), "-m", "auvsim"]
    res = subprocess.run(
        [*cmd, "run", "toy.yaml", "-o", "toy.h5", "-q"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    with h5py.File(tmp_path / "toy.h5") as f:
        beta = f["control/beta_rad"][:]
        np.testing.assert_allclose(f["estimate/state"][:, IK], f["measurement/y"][:, 0], atol=1e-12)
    assert len(beta) == 150
    (tmp_path / "glider.yaml").write_text(GLIDER)
    res = subprocess.run(
        [*cmd, "run", "glider.yaml", "-o", "glider.h5", "-q"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    with h5py.File(tmp_path / "glider.h5") as f:
        assert np.max(np.abs(f["plant/state"][-25:, IK])) < 0.5
    res = subprocess.run(
        [*cmd, "sweep", "box.yaml", "--offsets", "0:40:10", "--workers", "2", "-o", "sweep.h5", "-q"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    with h5py.File(tmp_path / "sweep.h5") as f:
        table = f["cases"][()]
        verdicts = [v.decode() if isinstance(v, bytes) else str(v) for v in table["verdict"]]
    assert len(verdicts) == 5 and "error" not in verdicts
    assert np.all(table["qp_failures"] == 0)  # every worker solved with the toy backend it discovered
    assert "failed to load" not in res.stderr
    # the parent process never saw the toys
    assert "toy_box" not in backends.QP_BACKENDS and "toy_fixed_gain" not in estimation.ESTIMATORS
    assert "toy_glider" not in VEHICLES


def test_a_plugin_that_fails_to_load_is_named_and_skipped(monkeypatch, capsys):
    """An entry point whose module does not import: one line on stderr naming it, the group and
    the error; auvsim's own models stay usable."""
    from importlib import metadata

    broken = metadata.EntryPoint(name="broken_law", value="auvsim_no_such_module", group="auvsim.controllers")
    monkeypatch.setattr(metadata, "entry_points", lambda group: [broken] if group == "auvsim.controllers" else [])
    monkeypatch.setattr(registry, "_discovered", False)
    monkeypatch.setattr(registry, "failures", [])
    registry.discover()
    err = capsys.readouterr().err
    assert "plug-in 'broken_law' (auvsim.controllers, auvsim_no_such_module" in err and "ModuleNotFoundError" in err
    assert registry.failures and "lti" in mpc.CONTROLLERS
