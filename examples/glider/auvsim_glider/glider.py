"""A glider in the vertical plane: heave, pitch rate and a stern plane, its surge held at the
cruise speed. A vehicle model of auvsim in one file (docs/vehicles.md, a vehicle of your own)."""

from pathlib import Path

from pydantic import Field

from auvsim.vehicle import (
    Finite,
    Pos,
    Quantity,
    Spec,
    VehicleError,
    VehicleModel,
    read_vehicle_file,
    register,
    validated,
)

HERE = Path(__file__).resolve().parent


class GliderSpec(Spec):
    """The glider's parameter file (glider.yaml): every key required, SI units."""

    name: str = Field(description="vehicle name")
    Zw: Finite = Field(description="heave damping, w_dot = Zw U w + ... [1/m]")
    Zww: Finite = Field(description="cross-flow drag, Zww w |w| [1/m]")
    Zdelta: Finite = Field(description="heave force of the plane, Zdelta U^2 d [1/m]")
    Mw: Finite = Field(description="Munk moment, q_dot = Mw U w + ... [1/m^2]")
    Mq: Finite = Field(description="pitch damping, Mq U q [1/m]")
    Mdelta: Finite = Field(description="pitch moment of the plane, Mdelta U^2 d [1/m^2] (negative: nose down)")
    restoring_per_s2: Pos = Field(description="hydrostatic restoring moment, -restoring sin(theta) [1/s^2]")
    plane_time_constant_s: Pos = Field(description="the plane follows its command: d_dot = (d_c - d) / T [s]")
    plane_max_rad: Pos = Field(description="saturation of the plane [rad]")


def load(file, base_dir=None):
    """``(parameters, text)`` of the parameter file ``file``: "default" is this model's own glider.yaml,
    else a path (relative to ``base_dir``, the scenario's folder)."""
    if file == "default":
        file = str(HERE / "glider.yaml")
    data, text, source = read_vehicle_file(file, base_dir)
    p = validated(GliderSpec, data, source)
    if p.Mdelta >= 0:
        raise VehicleError([f"{source}: Mdelta: must be negative (a plane down pitches the nose down)"])
    return p, text


def rates(m, p, s, delta_c):
    """The time derivatives of the glider's own states at the state ``s`` and the plane command."""
    U, w, q = s["u"], s["w"], s["q"]
    d = m.fmin(m.fmax(s["delta"], -p.plane_max_rad), p.plane_max_rad)  # no Python if: m.fmin, m.fmax, m.if_else
    w_dot = p.Zw * U * w + p.Zww * w * m.fabs(w) + p.Zdelta * U * U * d
    q_dot = p.Mw * U * w + p.Mq * U * q - p.restoring_per_s2 * m.sin(s["theta"]) + p.Mdelta * U * U * d
    return {"w": w_dot, "q": q_dot, "delta": (delta_c - d) / p.plane_time_constant_s}


register(
    VehicleModel(
        name="glider",
        title="a glider with heave, pitch rate and a stern plane (examples/glider)",
        states=(
            Quantity("w", "m/s", "heave speed, body z down"),
            Quantity("q", "rad/s", "pitch rate, positive nose up"),
            Quantity("delta", "rad", "stern-plane angle, positive trailing edge down"),
        ),
        inputs=(Quantity("delta_c", "rad", "stern-plane command"),),
        load=load,
        sources=("examples/glider: illustrative numbers, not a real vehicle",),
        rates=rates,
        input_bound=0.3,
        cruise_speed_mps=1.0,
        spec=GliderSpec,
    )
)
