"""The ``controller:`` block of the built-in controllers: one pydantic spec per model (LTI, LTV,
NMPC), on the keys every controller has (:class:`ControllerSpecBase`)."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator

from ..core.specs import NonNeg, Pos
from ..core.specs import Spec as _M


class Weights(_M):
    """The weights of the cost (eqs. 23, 28-30): P_c constant or a kappa^2 + b; R_c on theta^2."""

    mode: Literal["constant", "state_dependent"] = Field(
        description="constant: P_c = Pc; state_dependent: P_c = a kappa_hat^2 + b (eq. 30); required"
    )
    Pc: Pos = Field(
        150.0,
        description="P_c: the input (rudder) weight on beta^2 of eq. 28, mode constant (the "
        "paper's name, not Q/R's) [m^2/rad^2]; default 150",
    )
    Rc: NonNeg = Field(
        10.0,
        description="R_c: the pitch weight on theta^2 of eq. 28, kappa^2 weighs 1 (the paper's "
        "name, not Q/R's) [m^2/rad^2]; default 10",
    )
    a: NonNeg = Field(
        0.2, description="a of eq. 30, P_c = a kappa_hat^2 + b (mode state_dependent) [1/rad^2]; default 0.2"
    )
    b: Pos = Field(
        5.0, description="b of eq. 30, P_c = a kappa_hat^2 + b (mode state_dependent) [m^2/rad^2]; default 5"
    )
    # weight on (beta_i - beta_{i-1})^2, the first move against the last applied input
    dbeta: NonNeg = Field(
        0.0,
        description="input-rate weight w_d on (beta_i - beta_{i-1})^2, beyond the paper [m^2/rad^2]; default 0 (off)",
    )


class StateBounds(_M):
    """Softened state bounds (slacks penalised linearly and quadratically)."""

    pitch_max_rad: Annotated[float, Field(gt=0, le=math.pi, allow_inf_nan=False)] | None = Field(
        None,
        description="soft bound |theta_i| <= this, theta the pitch relative to the floor [rad]; default null: none",
    )
    altitude_min_m: Pos | None = Field(
        None, description="soft bound altitude_i >= this, below reference.altitude_m [m]; default null: none"
    )
    # linear and quadratic penalty on each slack
    slack_weight: Pos = Field(1e4, description="w_s of each slack's penalty w_s (s + s^2) in J; default 1e4")


class SolverSpec(_M):
    """PIQP settings."""

    max_iter: Annotated[int, Field(ge=1, le=10000)] = Field(
        250, description="QP iterations per step (daqp: 40 x this); default 250"
    )
    eps_abs: Pos = Field(1e-8, description="absolute tolerance of the QP (daqp: its primal_tol); default 1e-8")
    eps_rel: Pos = Field(1e-9, description="relative tolerance of the QP (piqp); default 1e-9")


class LTVOptions(_M):
    """LTV options beyond the paper (remedies for input chatter)."""

    trust_region_rad: Pos | None = Field(
        None,
        description="trust region |beta_i - beta*_i| <= this about the linearisation point [rad]; default null: none",
    )
    linearise_about: Literal["shifted_tail", "free_response"] = Field(
        "shifted_tail",
        description="shifted_tail (the last plan's tail, eq. 26) or free_response (zero input); default shifted_tail",
    )


class NMPCOptions(_M):
    """IPOPT limits per NMPC step."""

    max_iter: Annotated[int, Field(ge=1, le=10000)] = Field(100, description="IPOPT iterations per step; default 100")
    max_time_s: Pos = Field(1.0, description="IPOPT wall-time limit per step [s]; default 1")
    tol: Pos = Field(1e-8, description="IPOPT convergence tolerance (tol); default 1e-8")


class ControllerSpecBase(_M):
    """What every controller's spec has: the rudder bound, and the cost weights and state
    bounds the summary's closed-loop cost and bound figures are measured with. A new
    controller's spec subclasses it with ``model: Literal["its name"]`` and its own keys."""

    model: str = Field(description="the controller model (a registered name); required")
    beta_max_rad: Annotated[float, Field(gt=0, le=math.pi / 2, allow_inf_nan=False)] = Field(
        0.5, description="rudder bound |beta| <= this [rad]; default the vehicle model's (remus100 0.5, dsrv 0.349)"
    )
    weights: Weights = Field(
        Weights(mode="constant"),
        description="the weights of the summary's closed-loop cost J (eq. 28); default {mode: constant}",
    )
    state_bounds: StateBounds = Field(
        StateBounds(),
        description="softened state bounds (eq. 24; open_loop: the summary's figures only); default no bounds",
    )


def _qp_backend_schema(schema: dict) -> None:
    """The registered QP backends as the JSON schema's choices of ``qp_solver``."""
    from .backends import QP_BACKENDS

    schema["enum"] = list(QP_BACKENDS)


class PredictiveSpec(ControllerSpecBase):
    """The keys of the predictive controllers (LTI, LTV, NMPC; defaults are the paper's): the
    horizon, the input-rate bound, and the cost's weights, which they must be given."""

    horizon_steps: Annotated[int, Field(ge=1, le=500)] = Field(
        30, description="prediction horizon N [control steps]; default 30"
    )
    beta_rate_max_radps: Pos | None = Field(
        None, description="input-rate bound |beta_i - beta_{i-1}| <= this * dt_s [rad/s]; default null: none"
    )
    weights: Weights = Field(
        description="the cost's weights (eqs. 28-30): mode, Pc (input), Rc (pitch), a, b, dbeta; required"
    )


class LinearMPCSpec(PredictiveSpec):
    """The keys of the linear MPCs (LTI, LTV): the QP backend and its settings."""

    qp_solver: str = Field(
        "piqp",
        json_schema_extra=_qp_backend_schema,
        description="the QP backend (auvsim.mpc.backends.QP_BACKENDS: piqp; daqp with "
        "pip install 'auvsim[daqp]'; or a plug-in's); default piqp",
    )
    solver: SolverSpec = Field(
        SolverSpec(), description="the QP backend's settings; default max_iter 250, eps_abs 1e-8, eps_rel 1e-9"
    )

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

    model: Literal["lti"] = Field(description="lti: the model linearised once at the trim (eq. 25); required")


class LTVSpec(LinearMPCSpec):
    """LTV MPC: the model re-linearised along the shifted tail of the last plan (eqs. 26-27)."""

    model: Literal["ltv"] = Field(
        description="ltv: re-linearised every step along the last plan's tail (eqs. 26-27); required"
    )
    sqp_iterations: Annotated[int, Field(ge=1, le=50)] = Field(
        1, description="linearisations (QPs) per step; default 1 (the paper)"
    )
    ltv: LTVOptions = Field(
        LTVOptions(), description="LTV options beyond the paper (remedies for input chatter); default the paper's LTV"
    )


class NMPCSpec(PredictiveSpec):
    """Nonlinear MPC (eqs. 22-24) solved by IPOPT (needs CasADi)."""

    model: Literal["nmpc"] = Field(description="nmpc: nonlinear MPC (eqs. 22-24) by IPOPT, needs CasADi; required")
    nmpc: NMPCOptions = Field(
        NMPCOptions(), description="IPOPT limits per step; default max_iter 100, max_time_s 1, tol 1e-8"
    )
