"""Profile floors: a height ``H(X)`` along track, from a sinusoid or a CSV of points."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..core.errors import ScenarioError
from .base import SeaFloor, pack_profile


class ProfileFloor(SeaFloor):
    """A floor given by a profile vector (see :func:`auvsim.seafloor.base.pack_profile`)."""

    def __init__(self, fp: np.ndarray):
        self._fp = np.ascontiguousarray(fp, dtype=float)

    def profile(self) -> np.ndarray:
        """The profile vector given at construction."""
        return self._fp

    def process_std_xf(self, dt_s: float) -> float:
        """x_f follows the profile exactly in the plant; the EKF's model (eq. 13) does not: 1e-4."""
        return 1e-4


class SinusoidFloor(ProfileFloor):
    """``H(X) = amplitude sin(2 pi X / wavelength)``."""

    def __init__(self, amplitude_m: float, wavelength_m: float):
        self.amplitude_m = float(amplitude_m)
        self.k = 2.0 * math.pi / wavelength_m
        super().__init__(pack_profile(harmonics=[(self.amplitude_m, self.k)]))


class TableFloor(ProfileFloor):
    """Natural cubic spline through (distance, height) points; linear beyond the ends (``H'' = 0``)."""

    def __init__(self, distance_m: np.ndarray, height_m: np.ndarray):
        from scipy.interpolate import CubicSpline

        self.x0, self.x1 = float(distance_m[0]), float(distance_m[-1])
        super().__init__(pack_profile(spline=CubicSpline(distance_m, height_m, bc_type="natural")))


def read_profile_csv(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a two-column CSV (distance_m, height_m), optional header line; raise ValueError
    (or OSError) with a reason."""
    from ..core.yamlsafe import read_bounded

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


def build_profile(spec, base_dir: Path) -> ProfileFloor:
    """``seafloor: {model: profile, sinusoid: {...}}`` or ``{model: profile, csv: FILE}``."""
    if spec.sinusoid is not None:
        return SinusoidFloor(spec.sinusoid.amplitude_m, spec.sinusoid.wavelength_m)
    path = Path(spec.csv)
    if not path.is_absolute():
        path = Path(base_dir) / path
    try:
        d, h = read_profile_csv(path)
    except OSError as exc:
        raise ScenarioError([f"seafloor.csv: cannot read {path} ({exc.strerror or exc})"]) from None
    except ValueError as exc:
        raise ScenarioError([f"seafloor.csv: {path}: {exc}"]) from None
    return TableFloor(d, h)
