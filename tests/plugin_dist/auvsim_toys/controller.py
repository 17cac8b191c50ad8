"""A toy controller: a saturated proportional law on the estimated tracking error."""

from __future__ import annotations

from typing import Literal

import numpy as np

from auvsim import mpc
from auvsim.mpc import ControllerSpecBase, StepInfo
from auvsim.vehicle import IK


class ProportionalSpec(ControllerSpecBase):
    model: Literal["toy_proportional"]
    gain_radpm: float = 0.02  # rudder per metre of tracking error


class Proportional:
    """beta = clip(gain * kappa_hat, -beta_max, beta_max): positive beta pitches the nose down."""

    def __init__(self, spec, ctx):
        self.gain, self.beta_max = spec.gain_radpm, spec.beta_max_rad
        self.info, self.phase_s = StepInfo(), np.zeros(3)
        self.plan, self.tail, self.rate, self.u_prev = np.zeros(1), np.zeros(1), None, 0.0

    def step(self, x_hat):
        self.info.beta = self.u_prev = float(np.clip(self.gain * x_hat[IK], -self.beta_max, self.beta_max))
        self.info.status, self.info.weight = 1, 0.0
        return self.info


mpc.register("toy_proportional", ProportionalSpec, Proportional)
