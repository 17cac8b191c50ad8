"""Sea-floor models: the disturbance of eqs. (13)-(16).

Every model supplies the floor term ``f = C_f x_f`` of eq. (16), i.e. minus the
angular rate of the floor under the vehicle, ``theta*_dot = -f``.

* ``flat``: ``f = 0``.
* ``filtered_noise``: eq. (13) with ``C_f = 1``,
  ``x_f_dot = -x_f / tau_f + sigma_f sqrt(2 / tau_f) xi``; ``xi`` is unit white
  noise, realised as a sample of variance ``1 / dt`` held over each control
  period (zero-order hold), so that ``x_f`` has a stationary standard
  deviation of about ``sigma_f``.
* ``profile``: a given height ``H(X)`` along track (a CSV of distance and
  height, or a sinusoid). The floor angle is ``theta* = atan(H'(X))`` and
  ``f = -theta*_dot = -H''(X) X_dot / (1 + H'(X)^2)``; ``x_f`` then carries
  that value instead of obeying eq. (13).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class SeaFloor:
    """Base: ``kind``, ``tau_s`` and ``sigma_radps`` used by eq. (13)."""

    kind = "flat"
    tau_s = math.inf
    sigma_radps = 0.0
    driven_by_noise = False

    def f_of_position(self, X: float, Xdot: float) -> float | None:
        """``f`` for a profile floor at along-track position ``X``; ``None`` for state-driven floors."""
        return None

    def slope0(self) -> float:
        """Floor angle theta* [rad] at X = 0."""
        return 0.0

    def height0(self) -> float:
        """Floor height [m] at X = 0 (earth frame, up)."""
        return 0.0


class FlatFloor(SeaFloor):
    kind = "flat"


@dataclass
class FilteredNoiseFloor(SeaFloor):
    tau_s: float = 20.0
    sigma_radps: float = 5e-4
    kind = "filtered_noise"
    driven_by_noise = True


class ProfileFloor(SeaFloor):
    """A floor given as a height profile ``H(X)``; ``H``, ``H'`` and ``H''`` from ``_eval``."""

    kind = "profile"

    def _eval(self, X: float) -> tuple[float, float, float]:
        raise NotImplementedError

    def f_of_position(self, X, Xdot):
        _, h1, h2 = self._eval(X)
        return -h2 * Xdot / (1.0 + h1 * h1)

    def slope0(self):
        return math.atan(self._eval(0.0)[1])

    def height0(self):
        return self._eval(0.0)[0]


class SinusoidFloor(ProfileFloor):
    def __init__(self, amplitude_m: float, wavelength_m: float):
        self.amplitude_m = amplitude_m
        self.k = 2.0 * math.pi / wavelength_m

    def _eval(self, X):
        a, k = self.amplitude_m, self.k
        return a * math.sin(k * X), a * k * math.cos(k * X), -a * k * k * math.sin(k * X)


class TableFloor(ProfileFloor):
    """Cubic spline through (distance, height) points; linear beyond the ends (``H'' = 0``)."""

    def __init__(self, distance_m: np.ndarray, height_m: np.ndarray):
        from scipy.interpolate import CubicSpline

        self.x0, self.x1 = float(distance_m[0]), float(distance_m[-1])
        self._s = CubicSpline(distance_m, height_m, bc_type="natural")
        self._d1 = self._s.derivative(1)
        self._d2 = self._s.derivative(2)

    def _eval(self, X):
        if X < self.x0 or X > self.x1:
            e = self.x0 if X < self.x0 else self.x1
            slope = float(self._d1(e))
            return float(self._s(e)) + slope * (X - e), slope, 0.0
        return float(self._s(X)), float(self._d1(X)), float(self._d2(X))


def read_profile_csv(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a two-column CSV (distance_m, height_m), optional header line; raise ValueError
    (or OSError) with a reason."""
    from .yamlsafe import read_bounded

    try:
        content = read_bounded(path, "profile file").decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError("not a UTF-8 text file") from None
    rows = []
    for lineno, raw in enumerate(content.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        try:
            vals = [float(s.strip()) for s in line.split(",")]
        except ValueError:
            if not rows:
                continue  # a header line before the data
            raise ValueError(f"line {lineno}: expected two numbers, got {line!r}") from None
        if len(vals) != 2 or not all(math.isfinite(v) for v in vals):
            raise ValueError(f"line {lineno}: expected two finite numbers, got {line!r}")
        rows.append(vals)
    if len(rows) < 4:
        raise ValueError(f"needs at least 4 points, found {len(rows)}")
    arr = np.array(rows)
    if np.any(np.diff(arr[:, 0]) <= 0):
        raise ValueError("distances must be strictly increasing")
    return arr[:, 0], arr[:, 1]
