"""The ``seafloor:`` block of the built-in floor models (pydantic)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ..core.specs import NonNeg, Pos
from ..core.specs import Spec as _M


class Sinusoid(_M):
    """A sinusoidal height profile ``H(X) = amplitude sin(2 pi X / wavelength)``."""

    amplitude_m: NonNeg = Field(description="amplitude of the height H(X) [m]; required")
    wavelength_m: Pos = Field(description="wavelength of H(X) along track [m]; required")


class SeaFloorSpec(_M):
    """The ``seafloor:`` block of the built-in models. ``tau_s`` also sets eq. (13) in the
    internal model of the MPC and the EKF, whatever the true floor."""

    model: Literal["flat", "filtered_noise", "profile"] = Field(
        "filtered_noise", description="flat | filtered_noise (eq. 13) | profile (a height H(X)); default filtered_noise"
    )
    tau_s: Pos = Field(
        20.0,
        description="filter time constant tau_f of eq. (13) [s]; also the MPC's and EKF's "
        "internal model, whatever the floor; default 20",
    )
    sigma_radps: NonNeg = Field(
        5e-4, description="filtered_noise: stationary std sigma_f of the floor's angular rate x_f [rad/s]; default 5e-4"
    )
    csv: str | None = Field(
        None, description="profile: CSV of distance_m, height_m (relative to the scenario file); default null"
    )
    sinusoid: Sinusoid | None = Field(
        None, description="profile: H(X) = amplitude_m sin(2 pi X / wavelength_m); default null"
    )

    @model_validator(mode="after")
    def _profile(self):
        if self.model == "profile" and (self.csv is None) == (self.sinusoid is None):
            raise ValueError("model 'profile' needs exactly one of 'csv' or 'sinusoid'")
        if self.model != "profile" and (self.csv is not None or self.sinusoid is not None):
            raise ValueError(f"'csv' and 'sinusoid' belong to model 'profile', not {self.model!r}")
        return self
