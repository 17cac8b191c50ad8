"""The open-loop controller: a piecewise-constant input schedule, for step responses and model
validation (``controller: {model: open_loop, steps: [[t_s, input_rad], ...]}``).

Each pair is the commanded input (the rudder angle beta) from its time on; before the first
pair's time the input is 0. The controller ignores the estimate. Light to import (numpy and
pydantic only): the spec is needed when the controller is registered."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from ..core.specs import Finite
from .base import ControllerContext, Status, StepInfo
from .spec import ControllerSpecBase

_PAIR_SCHEMA = {"minItems": 2, "maxItems": 2}


class OpenLoopSpec(ControllerSpecBase):
    """An input schedule: ``steps`` the ``[time_s, input_rad]`` pairs, times >= 0 and strictly
    increasing, each input within ``beta_max_rad``."""

    model: Literal["open_loop"] = Field(description="open_loop: a piecewise-constant input schedule (steps); required")
    steps: list[list[Finite]] = Field(
        json_schema_extra={"minItems": 1, "items": {"type": "array", "items": {"type": "number"}, **_PAIR_SCHEMA}},
        description="[time_s, input_rad] pairs [s, rad]: the input from that time on (0 before the first "
        "time); required",
    )

    @field_validator("steps")
    @classmethod
    def _schedule(cls, v: list[list[float]], info: ValidationInfo) -> list[list[float]]:
        if not v:
            raise ValueError("at least one [time_s, input_rad] pair is needed")
        for i, pair in enumerate(v):
            if len(pair) != 2:
                raise ValueError(f"pair {i} has {len(pair)} numbers; each pair is [time_s, input_rad]")
        for i, (t, _) in enumerate(v):
            if t < 0:
                raise ValueError(f"pair {i}: time {t:g} s is negative; times must be >= 0")
            if i and t <= v[i - 1][0]:
                raise ValueError(
                    f"pair {i}: time {t:g} s is not after the time of pair {i - 1} "
                    f"({v[i - 1][0]:g} s); times must be strictly increasing"
                )
        beta_max = info.data.get("beta_max_rad")  # absent when beta_max_rad itself failed
        if beta_max is not None:
            for i, (_, u) in enumerate(v):
                if abs(u) > beta_max:
                    raise ValueError(f"pair {i}: input {u:g} rad is beyond beta_max_rad ({beta_max:g} rad)")
        return v


class OpenLoop:
    """The :class:`~auvsim.mpc.base.Controller` of an :class:`OpenLoopSpec`: step ``k`` (at
    ``k * dt_s``) applies the input of the last pair whose time is not after it (0 before the
    first). It counts its own steps; nothing is allocated per step."""

    def __init__(self, spec: OpenLoopSpec, ctx: ControllerContext):
        self.dt = float(ctx.dt_s)
        self.times = np.array([t for t, _ in spec.steps], dtype=float)
        self.inputs = np.array([u for _, u in spec.steps], dtype=float)
        self.beta_max = float(spec.beta_max_rad)
        self.rate = None
        self.u_prev = 0.0
        self.k = 0  # the next step
        self.next = 0  # the index of the next pair not yet applied
        self.info = StepInfo(weight=math.nan, status=int(Status.SOLVED))
        self.phase_s = np.zeros(3)
        self.plan = np.zeros(1)
        self.tail = np.zeros(1)

    def step(self, x_hat: np.ndarray) -> StepInfo:
        """The scheduled input of this step (``x_hat`` is not used)."""
        t = self.k * self.dt
        tol = 1e-9 * self.dt
        times, n = self.times, len(self.times)
        while self.next < n and times[self.next] <= t + tol:
            self.next += 1
        beta = float(self.inputs[self.next - 1]) if self.next else 0.0
        self.k += 1
        self.plan[0] = self.tail[0] = beta
        self.u_prev = beta
        info = self.info
        info.beta = beta
        info.weight = math.nan
        info.status = int(Status.SOLVED)
        info.iterations = 0
        info.solve_time_s = 0.0
        info.slack_pitch = info.slack_altitude = 0.0
        return info
