"""The default vehicle (the REMUS 100 of :mod:`auvsim.vehicle.remus100`) in one call, for tests,
examples and benchmarks: its :class:`~auvsim.vehicle.dynamics.Dynamics` at a propeller speed, the
trim's propeller speed and state, why a point is no trim.

These sit above the registry (:mod:`auvsim.vehicle.models`), which imports the model's equations:
the equations do not import the registry back.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .dynamics import Dynamics, trimmed
from .models import VEHICLES


def dynamics(p, nu: float, tau_f: float = 20.0, sigma_f: float = 0.0) -> Dynamics:
    """The REMUS 100 model's :class:`Dynamics` for the parameters ``p`` at the propeller speed
    ``nu`` [rev/s], with the floor filter of eq. (13)."""
    return Dynamics(VEHICLES["remus100"], dataclasses.replace(p, nu=float(nu)), {}, tau_f, sigma_f)


def trim_propeller(p, u0: float) -> float:
    """The propeller speed [rev/s] of the trim at ``u0`` [m/s] (:func:`auvsim.vehicle.remus100.trim`)."""
    return trimmed(VEHICLES["remus100"], p, u0).nu


def trim_state(u0: float) -> np.ndarray:
    """The operating point of eq. (25): surge ``u0`` [m/s], everything else zero (six states)."""
    x = np.zeros(6)
    x[0] = u0
    return x


def trim_residual(p, nu: float, u0: float) -> str:
    """Why the trim at ``u0`` with the propeller at ``nu`` is not an equilibrium, or ""."""
    return dynamics(p, nu, math.inf).trim_residual(trim_state(u0))
