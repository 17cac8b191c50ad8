"""The ``controller:`` block of the built-in controllers: one pydantic spec per model (LTI, LTV,
NMPC), on the keys every controller has (:class:`ControllerSpecBase`)."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator
from ..core.specs import NonNeg, Pos, Spec as _M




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


class LTVOptions(_M):
    """LTV options beyond the paper (remedies for input chatter)."""

    trust_region_rad: Pos | None = None  # |beta_i - beta*_i| <= this (the linearisation point)
    linearise_about: Literal["shifted_tail", "free_response"] = "shifted_tail"


class NMPCOptions(_M):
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


def _qp_backend_schema(schema: dict) -> None:
    """The registered QP backends as the JSON schema's choices of ``qp_solver``."""
    from .backends import QP_BACKENDS

    schema["enum"] = list(QP_BACKENDS)


class PredictiveSpec(ControllerSpecBase):
    """The keys of the predictive controllers (LTI, LTV, NMPC; defaults are the paper's): the
    horizon, the input-rate bound, and the cost's weights, which they must be given."""

    horizon_steps: Annotated[int, Field(ge=1, le=500)] = 30
    beta_rate_max_radps: Pos | None = None  # |beta_i - beta_{i-1}| <= this * dt_s
    weights: Weights


class LinearMPCSpec(PredictiveSpec):
    """The keys of the linear MPCs (LTI, LTV): the QP backend and its settings."""

    qp_solver: str = Field("piqp", json_schema_extra=_qp_backend_schema,
                           description="the QP backend (auvsim.mpc.backends.QP_BACKENDS: piqp; daqp with "
                                       "pip install 'auvsim[daqp]'; or a plug-in's)")
    solver: SolverSpec = SolverSpec()

    @field_validator("qp_solver")
    @classmethod
    def _registered_backend(cls, v: str) -> str:
        from .backends import QP_BACKENDS

        if v not in QP_BACKENDS:
            names = ", ".join(repr(n) for n in QP_BACKENDS)
            raise ValueError(f"{v!r} is not a registered QP backend; expected one of {names}")
        return v


class LTISpec(LinearMPCSpec):
    """LTI MPC: the model linearised once at the trim (eq. 25)."""

    model: Literal["lti"]


class LTVSpec(LinearMPCSpec):
    """LTV MPC: the model re-linearised along the shifted tail of the last plan (eqs. 26-27)."""

    model: Literal["ltv"]
    sqp_iterations: Annotated[int, Field(ge=1, le=50)] = 1  # linearisations per step (1 = the paper)
    ltv: LTVOptions = LTVOptions()


class NMPCSpec(PredictiveSpec):
    """Nonlinear MPC (eqs. 22-24) solved by IPOPT (needs CasADi)."""

    model: Literal["nmpc"]
    nmpc: NMPCOptions = NMPCOptions()
