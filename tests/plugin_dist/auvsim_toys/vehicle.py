"""A toy vehicle: a glider-like body with linear heave and pitch dynamics, its surge held at
the cruise speed. One file and one register line make it ``vehicle: {model: toy_glider}``."""

from __future__ import annotations

import yaml
from pydantic import Field

from auvsim.core.specs import Finite, Pos, Spec
from auvsim.vehicle import Quantity, VehicleModel, register
from auvsim.vehicle.params import read_vehicle_file, validated


class GliderSpec(Spec):
    name: str = "toy_glider"
    heave_damping_per_s: Pos = Field(0.8, description="a_w [1/s]")
    pitch_damping_per_s: Pos = Field(1.5, description="a_q [1/s]")
    pitch_stiffness_per_s2: Finite = Field(0.4, description="k_theta [1/s^2]")
    heave_gain_mps2_per_rad: Finite = Field(0.5, description="b_w [m/s^2/rad]")
    pitch_gain_per_s2: Finite = Field(-0.6, description="b_q [1/s^2] (a positive plane pitches the nose down)")


def load(file, base_dir=None):
    if file == "default":
        spec = GliderSpec()
        return spec, yaml.safe_dump(spec.model_dump(), sort_keys=False)
    data, text, source = read_vehicle_file(file, base_dir)
    return validated(GliderSpec, data, source), text


def rates(m, p, s, u):
    return {
        "w": -p.heave_damping_per_s * s["w"] + p.heave_gain_mps2_per_rad * u,
        "q": -p.pitch_damping_per_s * s["q"] - p.pitch_stiffness_per_s2 * s["theta"] + p.pitch_gain_per_s2 * u,
    }


register(
    VehicleModel(
        name="toy_glider",
        title="toy glider (linear heave and pitch)",
        states=(Quantity("w", "m/s", "heave speed"), Quantity("q", "rad/s", "pitch rate")),
        inputs=(Quantity("plane", "rad", "elevator angle"),),
        load=load,
        sources=("tests/plugin_dist",),
        rates=rates,
        input_bound=0.3,
        cruise_speed_mps=1.0,
    )
)
