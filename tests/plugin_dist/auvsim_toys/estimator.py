"""A toy estimator: a fixed-gain observer. The state is predicted by the internal model's
Euler step (eqs. 20-21) with the last input; the tracking error is then pulled towards the
altimeter's reading by a fixed gain (gain 1: the reading itself). Its covariance is a fixed
diagonal, so the NEES it reports is against that."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from auvsim import estimation
from auvsim.estimation import FLAG_NOT_FINITE
from auvsim.estimation.spec import EstimatorSpecBase
from auvsim.vehicle import IK


class FixedGainSpec(EstimatorSpecBase):
    kind: Literal["toy_fixed_gain"]
    gain: float = 0.5  # 0 < gain <= 1: the share of the altimeter's innovation taken
    std: float = 0.5  # the fixed standard deviation reported for every state


class FixedGain:
    def __init__(self, spec, ctx):
        self.gain, self.h = spec.gain, ctx.scenario.dt_s
        self.dyn = ctx.dyn
        self.alt = ctx.sensors.names.index("altitude")
        self.x = np.array(ctx.x_trim, dtype=float)
        self.cov = np.eye(self.x.size) * spec.std**2
        self.nis = np.full(1, math.nan)
        self._next = np.zeros(self.x.size)

    def start(self, x_true, y, rng):
        self.x[IK] = y[self.alt]

    def step_flags(self, beta, y):
        self.dyn.euler_step(self.x, beta, self.h, self._next)
        self.x[:] = self._next
        if not math.isfinite(y[self.alt]):
            return FLAG_NOT_FINITE
        self.x[IK] += self.gain * (y[self.alt] - self.x[IK])
        return 0

    def nees(self, x_true):
        e = self.x - x_true
        return float(e @ np.linalg.solve(self.cov, e))


estimation.register("toy_fixed_gain", FixedGainSpec, FixedGain)
