"""State-driven floors: ``flat`` and ``filtered_noise`` (eq. 13)."""

from __future__ import annotations

import math

from .base import SeaFloor


class FlatFloor(SeaFloor):
    """``f = 0``: a flat floor (eq. 13 without noise and without decay)."""


class FilteredNoiseFloor(SeaFloor):
    """Eq. (13) with ``C_f = 1``: ``x_f_dot = -x_f / tau_f + sigma_f sqrt(2 / tau_f) xi``; ``xi`` is
    unit white noise, realised as a sample of variance ``1 / dt`` held over each control period
    (zero-order hold), so that ``x_f`` has a stationary standard deviation of about ``sigma_f``."""

    driven_by_noise = True

    def __init__(self, tau_s: float = 20.0, sigma_radps: float = 5e-4):
        self.tau_s = float(tau_s)
        self.sigma_radps = float(sigma_radps)

    def process_std_xf(self, dt_s: float) -> float:
        """The std of eq. (13)'s noise over one step, ``sigma_f sqrt(2 dt / tau_f)`` (floored at 1e-7)."""
        return max(self.sigma_radps * math.sqrt(2.0 * dt_s / self.tau_s), 1e-7)

    def initial_std_xf(self) -> float:
        """The floor's stationary std ``sigma_f``."""
        return self.sigma_radps


def build_flat(spec, base_dir) -> FlatFloor:
    """``seafloor: {model: flat}``."""
    return FlatFloor()


def build_filtered_noise(spec, base_dir) -> FilteredNoiseFloor:
    """``seafloor: {model: filtered_noise, tau_s, sigma_radps}``."""
    return FilteredNoiseFloor(tau_s=spec.tau_s, sigma_radps=spec.sigma_radps)
