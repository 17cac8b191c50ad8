"""The ``controller:`` block of the built-in controllers (LTI, LTV, NMPC): pydantic specs."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

Pos = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class Weights(_M):
    """The weights of the cost (eqs. 23, 28-30): P_c constant or a kappa^2 + b; R_c on theta^2."""

    mode: Literal["constant", "state_dependent"]
    Pc: Pos = 150.0
    Rc: NonNeg = 10.0
    a: NonNeg = 0.2
    b: Pos = 5.0
    dbeta: NonNeg = 0.0  # weight on (beta_i - beta_{i-1})^2, the first move against the last applied input


class StateBounds(_M):
    """Softened state bounds (slacks penalised linearly and quadratically)."""

    pitch_max_rad: Annotated[float, Field(gt=0, le=math.pi, allow_inf_nan=False)] | None = None
    altitude_min_m: Pos | None = None
    slack_weight: Pos = 1e4  # linear and quadratic penalty on each slack


class SolverSpec(_M):
    """PIQP settings."""

    max_iter: Annotated[int, Field(ge=1, le=10000)] = 250
    eps_abs: Pos = 1e-8
    eps_rel: Pos = 1e-9


class LTVSpec(_M):
    """LTV options beyond the paper (remedies for input chatter)."""

    trust_region_rad: Pos | None = None  # |beta_i - beta*_i| <= this (the linearisation point)
    linearise_about: Literal["shifted_tail", "free_response"] = "shifted_tail"


class NMPCSpec(_M):
    """IPOPT limits per NMPC step."""

    max_iter: Annotated[int, Field(ge=1, le=10000)] = 100  # IPOPT iterations per step
    max_time_s: Pos = 1.0  # IPOPT wall-time limit per step
    tol: Pos = 1e-8


class ControllerSpecBase(_M):
    """What every controller's spec has: the rudder bound, and the cost weights and state
    bounds the summary's closed-loop cost and bound figures are measured with. A new
    controller's spec subclasses it with ``model: Literal["its name"]`` and its own keys."""

    model: str
    beta_max_rad: Annotated[float, Field(gt=0, le=math.pi / 2, allow_inf_nan=False)] = 0.5
    weights: Weights = Weights(mode="constant")
    state_bounds: StateBounds = StateBounds()


class ControllerSpec(ControllerSpecBase):
    """The built-in controllers' options (defaults are the paper's)."""

    model: Literal["lti", "ltv", "nmpc"]
    horizon_steps: Annotated[int, Field(ge=1, le=500)] = 30
    beta_rate_max_radps: Pos | None = None  # |beta_i - beta_{i-1}| <= this * dt_s
    sqp_iterations: Annotated[int, Field(ge=1, le=50)] = 1  # ltv: linearisations per step (1 = the paper)
    weights: Weights
    qp_solver: Literal["piqp", "daqp"] = "piqp"  # the QP backend of lti/ltv (daqp: pip install 'auvsim[daqp]')
    solver: SolverSpec = SolverSpec()
    ltv: LTVSpec = LTVSpec()
    nmpc: NMPCSpec = NMPCSpec()
