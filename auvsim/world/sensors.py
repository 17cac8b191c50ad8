"""Measurements (eq. 18): altitude with Gaussian noise, optional pitch, pitch rate,
surge and heave speed. Every sensor is linear in the state: ``y = H x + eta``.

The pitch sensor reports the pitch relative to the floor (theta of eq. 15), as an
AHRS pitch corrected by the DVL's bottom slope would; the altitude is reported
as altitude minus the reference altitude (kappa), so that ``y = kappa + eta``.
"""

from __future__ import annotations

import numpy as np

from ..vehicle.state import IK, IQ, ITH, IU, IW, NX

SENSOR_STATE = {"altitude": IK, "pitch": ITH, "pitch_rate": IQ, "surge": IU, "heave": IW}
SENSOR_UNITS = {"altitude": "m", "pitch": "rad", "pitch_rate": "rad/s", "surge": "m/s", "heave": "m/s"}


class Sensors:
    """The sensors of a scenario (eq. 18): ``y = H x + eta`` with independent Gaussian noise."""

    def __init__(self, spec, rng: np.random.Generator, nx: int = NX):
        self.names: list[str] = []
        stds = []
        for name in SENSOR_STATE:
            s = getattr(spec, name)
            if s is None:
                continue
            self.names.append(name)
            stds.append(float(next(iter(s.model_dump().values()))))
        self.std = np.array(stds)
        self.H = np.zeros((len(self.names), nx))  # the paper's states lead every vehicle's layout
        for i, name in enumerate(self.names):
            self.H[i, SENSOR_STATE[name]] = 1.0
        self.R = np.diag(np.maximum(self.std, 1e-6) ** 2)
        self.rng = rng
        self._noise = np.zeros(len(self.names))
        self.y = np.zeros(len(self.names))

    def measure(self, x: np.ndarray) -> np.ndarray:
        """Noisy measurement of the true state ``x``; returns an internal buffer."""
        self._noise[:] = self.rng.standard_normal(len(self.names))
        self._noise *= self.std
        np.dot(self.H, x, out=self.y)
        self.y += self._noise
        return self.y
