"""A new controller and a new sea floor are one definition plus one registry line each.

The test defines both here (nothing else in auvsim changes), registers them, and runs a
scenario file that names them through ``auvsim run`` end to end; the results file must
show the toy law and the toy floor exactly. The recipes are in docs/architecture.md.
"""

from __future__ import annotations

import math
from typing import Literal

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from auvsim import mpc, seafloor
from auvsim.core import registry
from auvsim.app.cli import app
from auvsim.mpc import ControllerSpecBase, StepInfo
from auvsim.seafloor import ProfileFloor, pack_profile
from auvsim.seafloor.spec import SeaFloorSpec
from auvsim.vehicle import IK


# -- a toy controller: a saturated proportional law on the estimated tracking error ---------------
class ProportionalSpec(ControllerSpecBase):
    model: Literal["toy_proportional"]
    gain_radpm: float = 0.02  # rudder per metre of tracking error


class Proportional:
    """beta = clip(gain * kappa_hat, -beta_max, beta_max): positive beta pitches the nose down."""

    def __init__(self, spec, ctx):
        self.gain, self.beta_max = spec.gain_radpm, spec.beta_max_rad
        self.info, self.phase_s = StepInfo(), np.zeros(3)
        self.plan, self.tail, self.rate, self.u_prev = np.zeros(1), np.zeros(1), None, 0.0

    def step(self, x_hat):
        self.info.beta = self.u_prev = float(np.clip(self.gain * x_hat[IK], -self.beta_max, self.beta_max))
        self.info.status, self.info.weight = 1, 0.0
        return self.info


# -- a toy sea floor: two superposed sinusoids ---------------------------------------------------
class TwoWavesSpec(SeaFloorSpec):
    model: Literal["toy_two_waves"]
    amplitudes_m: list[float] = [3.0, 1.0]
    wavelengths_m: list[float] = [400.0, 90.0]


def two_waves(spec, base_dir):
    return ProfileFloor(pack_profile(harmonics=[(a, 2 * math.pi / lam)
                                                for a, lam in zip(spec.amplitudes_m, spec.wavelengths_m)]))


@pytest.fixture
def plugins():
    mpc.register("toy_proportional", ProportionalSpec, Proportional)
    seafloor.register("toy_two_waves", TwoWavesSpec, two_waves)
    yield
    del mpc.CONTROLLERS["toy_proportional"], seafloor.FLOORS["toy_two_waves"]
    registry.changed()


SCENARIO = """name: toy
duration_s: 30
seed: 4
initial: {offset_m: 8}
seafloor: {model: toy_two_waves, amplitudes_m: [3.0, 1.0], wavelengths_m: [400.0, 90.0]}
estimator: {kind: truth}
controller: {model: toy_proportional, gain_radpm: 0.03, beta_max_rad: 0.2}
"""


def test_a_registered_controller_and_floor_run_from_a_scenario_file(plugins, tmp_path):
    scen = tmp_path / "toy.yaml"
    scen.write_text(SCENARIO)
    out = tmp_path / "toy.h5"
    res = CliRunner().invoke(app, ["run", str(scen), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    with h5py.File(out) as f:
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
