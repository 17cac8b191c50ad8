"""The registry of vehicle models: what each declares of itself (its states, inputs, parameter
file, equations and sources), chosen in a scenario by ``vehicle: {model: NAME}``.

A model's own states are placed in auvsim's composed state vector
``(u, w, q, theta, kappa, x_f, <other states>)`` (:mod:`auvsim.vehicle.composed`): the body
velocities ``u``, ``w``, ``q`` where the model has them (a model that holds one constant gets it
carried with a zero rate), the pitch relative to the floor ``theta``, the tracking error
``kappa`` and the sea-floor filter ``x_f`` (eqs. 13, 15, 17) are auvsim's, the model's further
states (actuators) follow. A model's ``rates`` are its equations of motion, written once on a
math namespace; every Jacobian is CasADi's automatic derivative of them, and every kernel a step
needs is generated from them (:mod:`auvsim.vehicle.codegen`), the same way for every model. Built
in: ``remus100`` (the REMUS 100 class AUV in the paper's eqs. 1-17, :mod:`auvsim.vehicle.remus100`)
and ``dsrv`` (the NPS DSRV, :mod:`auvsim.vehicle.dsrv`). An installed package adds a model through the entry-point group
``auvsim.vehicles`` (:mod:`auvsim.core.registry`); docs/vehicles.md has the recipe.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..core import registry
from . import dsrv, params, remus100


@dataclass(frozen=True)
class Quantity:
    """A state or an input of a vehicle model: its name, SI unit and meaning."""

    name: str
    unit: str
    meaning: str


def _no_scaling(p, length_scale: float):
    from .params import VehicleError

    if float(length_scale) != 1.0:
        raise VehicleError([f"length_scale: this model has no scaling law; expected 1, got {length_scale:g}"])
    return p


def _as_dict(p) -> dict:
    dump = getattr(p, "model_dump", None)
    return dump() if dump is not None else dict(vars(p))


@dataclass(frozen=True)
class VehicleModel:
    """A registered vehicle model.

    ``load(file, base_dir) -> (parameters, file text)`` reads a parameter file of the model
    (``"default"``: the model's own; raise :class:`auvsim.vehicle.VehicleError` naming the key);
    ``states`` are the model's own states (those named ``u``, ``w``, ``q`` take those roles);
    ``rates(m, p, s, u) -> {state: derivative}`` its equations of motion on the math namespace
    ``m`` (``m.sin``, ``m.cos``, ``m.sqrt``, ``m.fmin``, ``m.fmax``, ``m.if_else``, ...) for the
    parameters ``p``, the composed state ``s`` by name (``s["theta"]`` the absolute pitch; a role
    the model holds constant at its value) and the input ``u``; ``input_bound`` the input's
    physical bound (the default ``controller.beta_max_rad``; None: the scenario's default);
    ``cruise_speed_mps`` the default ``cruise_speed_mps`` (None: the scenario's); ``scale(p, L)``
    the parameters at ``vehicle.length_scale``; ``as_dict(p)`` them for the results file;
    ``trim(p, cruise_speed_mps, surge_rate) -> p``, if given, the parameters at the operating
    point for a model with a parameter the trim sets (remus100's propeller speed: ``surge_rate(p)``
    is the model's u_dot at the cruise speed, everything else 0); ``floor_angle``, whether the floor
    angle theta* is a state of its composed model (None, the default: where its ``rates`` read the
    pitch, :func:`auvsim.vehicle.composed.reads_absolute_pitch`). ``sources`` name where its
    equations and numbers come from (docs/vehicles.md has the mapping)."""

    name: str
    title: str
    states: tuple[Quantity, ...]
    inputs: tuple[Quantity, ...]
    load: Callable
    sources: tuple[str, ...]
    rates: Callable | None = None
    input_bound: float | None = None
    cruise_speed_mps: float | None = None
    scale: Callable = _no_scaling
    as_dict: Callable = _as_dict
    trim: Callable | None = None
    floor_angle: bool | None = None  # theta* a state of the composed model (None: if the rates read the pitch)
    spec: type | None = None  # the parameter file's spec class (auvsim validate tells its files by its keys)


VEHICLES: dict[str, VehicleModel] = {}


def register(model: VehicleModel) -> None:
    """Make a vehicle model known to the scenario schema (``vehicle.model``) and to ``auvsim
    vehicles`` (re-registering a name replaces it)."""
    registry.add(VEHICLES, model)


register(
    VehicleModel(
        name="remus100",
        title="REMUS 100 class AUV (about 1.6 m) in the seed paper's eqs. (1)-(17)",
        states=(
            Quantity("u", "m/s", "surge speed"),
            Quantity("w", "m/s", "heave speed (body z down)"),
            Quantity("q", "rad/s", "pitch rate, positive nose up"),
        ),
        inputs=(
            Quantity(
                "beta", "rad", "stern-plane angle, positive trailing edge down; |beta| <= controller.beta_max_rad"
            ),
        ),
        load=params.load_vehicle,
        sources=(
            "T. Prestero, MS thesis MIT/WHOI 2001 (masses, added masses, fins, M_qq)",
            "B. Allen et al., OCEANS 1997/2000 (axial drag)",
            "T. I. Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, 2021; "
            "Python Vehicle Simulator remus100.py (rho, propeller)",
        ),
        rates=remus100.rates,
        input_bound=0.5,
        cruise_speed_mps=1.5,
        scale=params.scaled,
        as_dict=params.as_dict,
        trim=remus100.trim,
        spec=params.VehicleSpec,
    )
)

register(
    VehicleModel(
        name="dsrv",
        title="NPS DSRV (5.0 m), Healey 1992, as in Fossen's Python Vehicle Simulator",
        states=(
            Quantity("w", "m/s", "heave speed (body z down)"),
            Quantity("q", "rad/s", "pitch rate, positive nose up"),
            Quantity("delta", "rad", "actual stern-plane angle, positive trailing edge down (nose down moment)"),
        ),
        inputs=(
            Quantity("delta_c", "rad", "stern-plane command; the plane follows with T = 1 s and saturates at 20 deg"),
        ),
        load=dsrv.load,
        sources=(
            "A. J. Healey, Marine Vehicle Dynamics Lecture Notes, Naval Postgraduate School, 1992",
            "T. I. Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, 2021; "
            "Python Vehicle Simulator DSRV.py (coefficients as published)",
        ),
        rates=dsrv.rates,
        input_bound=0.3490658503988659,
        cruise_speed_mps=4.11,
        spec=dsrv.DSRVSpec,
    )
)
