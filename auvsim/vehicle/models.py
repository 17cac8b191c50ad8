"""The registry of vehicle models: what each declares of itself (its states, inputs, parameter
file and sources), chosen in a scenario by ``vehicle: {model: NAME}``.

A vehicle model's own states come first in auvsim's state vector; the states the paper adds,
the tracking error ``kappa`` and the sea-floor filter ``x_f`` (eqs. 13, 17), are auvsim's and
follow them. Today one model is built in, ``remus100`` (the REMUS 100 class AUV mapped into the
paper's eqs. 1-17, :mod:`auvsim.vehicle.equations`); its equations are the ones auvsim's plant,
EKF and MPC kernels are written for. An installed package can add a model through the
entry-point group ``auvsim.vehicles`` (:mod:`auvsim.core.registry`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ..core import registry
from .state import STATE_NAMES, STATE_UNITS


@dataclass(frozen=True)
class Quantity:
    """A state or an input of a vehicle model: its name, SI unit and meaning."""

    name: str
    unit: str
    meaning: str


@dataclass(frozen=True)
class VehicleModel:
    """A registered vehicle model. ``load(file, base_dir) -> (parameters, file text)`` reads a
    parameter file of the model (``"default"``: the model's own); ``sources`` name where its
    equations and numbers come from (docs/vehicles.md has the mapping)."""

    name: str
    title: str
    states: tuple[Quantity, ...]
    inputs: tuple[Quantity, ...]
    load: Callable
    sources: tuple[str, ...]


VEHICLES: dict[str, VehicleModel] = {}


def register(model: VehicleModel) -> None:
    """Make a vehicle model known to the scenario schema (``vehicle.model``) and to ``auvsim
    vehicles`` (re-registering a name replaces it)."""
    registry.add(VEHICLES, model)


def _load_remus100(file: str, base_dir=None):
    from .params import load_vehicle

    return load_vehicle(file, base_dir)


_REMUS_STATES = ("surge speed", "heave speed (body z down)", "pitch rate, positive nose up",
                 "pitch relative to the floor (eq. 15), positive nose up")
register(VehicleModel(
    name="remus100",
    title="REMUS 100 class AUV (about 1.6 m) in the seed paper's eqs. (1)-(17)",
    states=tuple(Quantity(n, u, m) for n, u, m in zip(STATE_NAMES, STATE_UNITS, _REMUS_STATES)),
    inputs=(Quantity("beta", "rad", "stern-plane angle, positive trailing edge down; |beta| <= controller.beta_max_rad"),),
    load=_load_remus100,
    sources=("T. Prestero, MS thesis MIT/WHOI 2001 (masses, added masses, fins, M_qq)",
             "B. Allen et al., OCEANS 1997/2000 (axial drag)",
             "T. I. Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, 2021; "
             "Python Vehicle Simulator remus100.py (rho, propeller)"),
))
