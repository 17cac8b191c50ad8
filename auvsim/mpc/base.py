"""What the closed loop may rely on in a controller: the :class:`Controller` protocol, the
per-step :class:`StepInfo`, named :class:`Status` codes, and the common :func:`fallback`."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


class Status(enum.IntEnum):
    """Status of a control step's optimisation, recorded per step in ``solver/status``.
    PIQP's codes where they mean the same; IPOPT's outcomes are mapped onto them."""

    SOLVED = 1
    NOT_RUN = 0  # the run had ended before this step
    MAX_ITER_REACHED = -1
    PRIMAL_INFEASIBLE = -2
    DUAL_INFEASIBLE = -3
    TIME_LIMIT_REACHED = -4  # NMPC (IPOPT) only
    NUMERICS = -8  # also: the prediction was not finite, no QP was solved
    UNSOLVED = -9
    INVALID_SETTINGS = -10
    EXCEPTION = -100  # the solver call raised


STATUS_NAMES = {int(s): s.name.lower() for s in Status}


@dataclass
class StepInfo:
    """What one control step did; fields are overwritten each step (no allocation)."""

    beta: float = 0.0
    weight: float = 0.0
    status: int = 0
    iterations: int = 0
    solve_time_s: float = 0.0
    slack_pitch: float = 0.0
    slack_altitude: float = 0.0


@dataclass(frozen=True)
class ControllerContext:
    """What a controller is built from besides its spec: the internal model, the step, the
    operating point and the reference altitude."""

    dyn: object  # auvsim.vehicle.Dynamics of the internal model
    dt_s: float
    x_trim: np.ndarray
    reference_altitude_m: float


@runtime_checkable
class Controller(Protocol):
    """A controller of the closed loop (algorithm 4.1, steps 2-6).

    ``step(x_hat)`` returns the :class:`StepInfo` of the step (its ``beta`` is applied over
    the next period); ``phase_s`` (3,) holds the wall time of linearise, build and solve of
    the last step. :func:`fallback` needs ``info``, ``tail`` (the shifted last plan),
    ``plan``, ``beta_max``, ``rate`` (per-step rate bound or None) and ``u_prev`` (the last
    applied input)."""

    info: StepInfo
    phase_s: np.ndarray
    plan: np.ndarray
    tail: np.ndarray
    beta_max: float
    rate: float | None
    u_prev: float

    def step(self, x_hat: np.ndarray) -> StepInfo:
        """One control step from the estimate ``x_hat`` (6,)."""


def fallback(ctrl: Controller, status: int, keep_solver_info: bool = False) -> StepInfo:
    """A failed step of any controller: apply the shifted tail of the last good plan, clipped
    to the bounds and to the rate bound from the last applied input; the status is recorded."""
    info = ctrl.info
    info.status = int(status)
    if not keep_solver_info:
        info.iterations = 0
        info.solve_time_s = 0.0
        info.weight = math.nan
    np.clip(ctrl.tail, -ctrl.beta_max, ctrl.beta_max, out=ctrl.plan)
    if ctrl.rate is not None:
        ctrl.plan[0] = min(max(ctrl.plan[0], ctrl.u_prev - ctrl.rate), ctrl.u_prev + ctrl.rate)
    info.beta = float(ctrl.plan[0])
    info.slack_pitch = info.slack_altitude = math.nan
    ctrl.u_prev = info.beta
    return info
