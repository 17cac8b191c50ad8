"""The NPS deep submergence rescue vehicle (DSRV): Healey (1992) as published in Fossen's Python
Vehicle Simulator (``vehicles/DSRV.py``), a built-in vehicle model (``vehicle: {model: dsrv}``).

Its own states are the heave speed ``w`` [m/s], the pitch rate ``q`` [rad/s] and the stern-plane
angle ``delta`` [rad]; the surge is held at the cruise speed ``U0`` (the composed layout of
:mod:`auvsim.vehicle.composed` carries it as a constant ``u``); the pitch is auvsim's ``theta``.
The input is the stern-plane command ``delta_c`` [rad]; the actual plane follows it with the
time constant ``T`` and saturates at ``stern_plane_max_rad``. With the published non-dimensional
coefficients applied to dimensional ``w`` and ``q`` as the source applies them::

    m11 = m - Zwdot, m12 = -Zqdot, m21 = -Mwdot, m22 = Iy - Mqdot, detM = m11 m22 - m12 m21
    U = sqrt(U0^2 + w^2), M_theta = Mtheta_U2 / U^2, d = clip(delta, +-delta_max)
    Z = Zq q + Zw w + Zdelta d,  M = Mq q + Mw w + M_theta theta + Mdelta d
    w_dot = (m22 Z - m12 M) / detM,  q_dot = (-m21 Z + m11 M) / detM,  delta_dot = (delta_c - d) / T

``theta`` here is the absolute pitch (the restoring moment is hydrostatic); docs/vehicles.md maps
the frames (the source's NED, z down, is auvsim's body frame with the earth z up).
"""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field

from ..core.specs import Finite, Pos
from ..core.specs import Spec as _M
from .params import VehicleError, read_vehicle_file, validated


class DSRVMass(_M):
    """Non-dimensional mass, inertia and added masses (Healey 1992)."""

    m: Pos = Field(description="mass [1]")
    Iy: Pos = Field(description="pitch inertia [1]")
    Zwdot: Finite = Field(description="added mass Z_wdot [1]")
    Zqdot: Finite = Field(description="added mass Z_qdot [1]")
    Mwdot: Finite = Field(description="added inertia M_wdot [1]")
    Mqdot: Finite = Field(description="added inertia M_qdot [1]")


class DSRVDerivatives(_M):
    """Non-dimensional hydrodynamic derivatives (Healey 1992)."""

    Zw: Finite = Field(description="Z_w [1]")
    Zq: Finite = Field(description="Z_q [1]")
    Zdelta: Finite = Field(description="Z_delta [1]")
    Mw: Finite = Field(description="M_w [1]")
    Mq: Finite = Field(description="M_q [1]")
    Mdelta: Finite = Field(description="M_delta [1]")
    Mtheta_U2: Finite = Field(description="M_theta U^2: the pitch restoring moment is Mtheta_U2 / U^2 [m^2/s^2]")


class DSRVSpec(_M):
    """A DSRV parameter file (``auvsim/data/dsrv.yaml`` is the published vehicle)."""

    name: str = Field(description="vehicle name")
    length_m: Pos = Field(description="length L [m]")
    cruise_speed_mps: Pos = Field(description="constant surge U0 [m/s]: the scenario's default cruise_speed_mps")
    stern_plane_time_constant_s: Pos = Field(description="T of the stern-plane actuator [s]")
    stern_plane_max_rad: Annotated[float, Field(gt=0, le=math.pi / 2, allow_inf_nan=False)] = Field(
        description="saturation of the actual stern plane [rad]; the controller's default beta_max_rad"
    )
    mass: DSRVMass
    derivatives: DSRVDerivatives


def load(file: str, base_dir=None):
    """A DSRV parameter file (``"default"``: the published vehicle): ``(DSRVSpec, text)``."""
    data, text, source = read_vehicle_file(file, base_dir, "dsrv.yaml")
    spec = validated(DSRVSpec, data, source)
    ms = spec.mass
    m11, m12, m21, m22 = ms.m - ms.Zwdot, -ms.Zqdot, -ms.Mwdot, ms.Iy - ms.Mqdot
    if not m11 * m22 - m12 * m21 > 0.0:
        raise VehicleError(
            [
                f"{source}: mass: the mass matrix [[m - Zwdot, -Zqdot], [-Mwdot, Iy - Mqdot]] "
                "must have a positive determinant"
            ]
        )
    return spec, text


def rates(m, p: DSRVSpec, s: dict, delta_c):
    """The time derivatives of the DSRV's own states (``w``, ``q``, ``delta``) at the composed
    state ``s`` (``theta``: the absolute pitch; ``u``: the constant surge U0) and command ``delta_c``."""
    ms, d = p.mass, p.derivatives
    m11, m12, m21, m22 = ms.m - ms.Zwdot, -ms.Zqdot, -ms.Mwdot, ms.Iy - ms.Mqdot
    det = m11 * m22 - m12 * m21
    w, q, th = s["w"], s["q"], s["theta"]
    U2 = s["u"] * s["u"] + w * w
    lim = p.stern_plane_max_rad
    delta = m.fmin(m.fmax(s["delta"], -lim), lim)
    Z = d.Zq * q + d.Zw * w + d.Zdelta * delta
    M = d.Mq * q + d.Mw * w + (d.Mtheta_U2 / U2) * th + d.Mdelta * delta
    return {
        "w": (m22 * Z - m12 * M) / det,
        "q": (-m21 * Z + m11 * M) / det,
        "delta": (delta_c - delta) / p.stern_plane_time_constant_s,
    }
