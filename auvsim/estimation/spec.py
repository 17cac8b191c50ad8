"""The ``estimator:`` block of the built-in estimators (the EKF, the true state): pydantic specs."""

from __future__ import annotations

import math
import sys
from typing import Annotated, Literal

from pydantic import Field, field_validator

from ..core.specs import NonNeg
from ..core.specs import Spec as _M


class StateStd(_M):
    """Standard deviations per state, in the state's units (m/s, m/s, rad/s, rad, m, rad/s)."""

    u: NonNeg
    w: NonNeg
    q: NonNeg
    theta: NonNeg
    kappa: NonNeg
    x_f: NonNeg


class ProcessStd(StateStd):
    """Process noise per control step; ``null`` takes the discretisation's default
    (:mod:`auvsim.estimation.setup`); ``x_f: null`` derives it from the sea-floor model
    (``sigma_f sqrt(2 dt / tau_f)``, or a small floor for flat and profile floors)."""

    u: NonNeg | None = Field(None, description="surge speed u [m/s]; default null: 1e-3 (euler) or 1e-5 (rk4)")
    w: NonNeg | None = Field(None, description="heave speed w [m/s]; default null: 1e-3 (euler) or 1e-5 (rk4)")
    q: NonNeg | None = Field(None, description="pitch rate q [rad/s]; default null: 1e-3 (euler) or 1e-5 (rk4)")
    theta: NonNeg | None = Field(None, description="pitch theta [rad]; default null: 1e-4 (euler) or 1e-5 (rk4)")
    kappa: NonNeg | None = Field(None, description="tracking error kappa [m]; default null: 1e-3 (euler) or 1e-4 (rk4)")
    x_f: NonNeg | None = Field(
        None,
        description="floor filter x_f [rad/s]; default null: sigma_f sqrt(2 dt / tau_f) "
        "(filtered_noise), 1e-6 flat, 1e-4 profile",
    )


class InitialStd(StateStd):
    """Initial estimate uncertainty; ``kappa: null`` takes the altitude sensor's std,
    ``x_f: null`` the sea floor's sigma_radps (or a small floor)."""

    u: NonNeg = Field(0.1, description="surge speed u [m/s]; default 0.1")
    w: NonNeg = Field(0.1, description="heave speed w [m/s]; default 0.1")
    q: NonNeg = Field(0.05, description="pitch rate q [rad/s]; default 0.05")
    theta: NonNeg = Field(0.2, description="pitch theta [rad]; default 0.2")
    kappa: NonNeg | None = Field(None, description="tracking error kappa [m]; default null: sensors.altitude.std_m")
    x_f: NonNeg | None = Field(
        None, description="floor filter x_f [rad/s]; default null: sigma_radps (filtered_noise), else 1e-3"
    )


# The smallest gate probability whose chi-square threshold is a normal double for one sensor (the
# fewest a scenario has, and the smallest quantile): near 0 the quantile of 1 degree of freedom
# is pi q^2 / 2, so below sqrt(2 x_min / pi) = 1.19e-154 it underflows (to 0 from about 1e-162,
# which the filter would read as "no gate").
GATE_PROBABILITY_MIN = math.sqrt(2.0 * sys.float_info.min / math.pi)


class EstimatorSpecBase(_M):
    """What every estimator's spec has: its ``kind``. A new estimator's spec subclasses it with
    ``kind: Literal["its name"]`` and its own keys."""

    kind: str


class TruthSpec(EstimatorSpecBase):
    """No estimator: the controller sees the true state."""

    kind: Literal["truth"] = Field(
        description="truth: no estimator, the controller sees the true state; required to choose it"
    )


class EKFSpec(EstimatorSpecBase):
    """The EKF of step 1 of algorithm 4.1."""

    kind: Literal["ekf"] = Field("ekf", description="ekf: the EKF of step 1 of algorithm 4.1; default ekf")
    discretisation: Literal["euler", "rk4"] = Field(
        "euler",
        description="the EKF's model: euler (eqs. 20-21, the paper) or rk4 (the plant's sub-steps); default euler",
    )
    initial_estimate: Literal["trim", "sampled"] = Field(
        "trim",
        description="x_hat_0: trim (the trim state) or sampled (the true state plus an error drawn from "
        "initial_std: a Monte Carlo consistency test); default trim",
    )
    # innovation gate: reject a measurement whose normalised innovation squared exceeds the
    # chi-square quantile of this probability (null: no gate)
    gate_probability: Annotated[float, Field(gt=0, lt=1, allow_inf_nan=False)] | None = Field(
        0.9999,
        description="innovation gate: reject a reading whose NIS exceeds the chi-square quantile of this "
        "probability [1]; null: no gate; default 0.9999",
    )
    process_std: ProcessStd = Field(
        ProcessStd(),
        description="process-noise std per control step, per state; null: "
        "the defaults (docs/model.md); default all null",
    )
    initial_std: InitialStd = Field(
        InitialStd(), description="std of the initial estimate's error, per state; default u, w 0.1, q 0.05, theta 0.2"
    )

    @field_validator("gate_probability")
    @classmethod
    def _gate_threshold_representable(cls, v: float | None) -> float | None:
        if v is not None and v < GATE_PROBABILITY_MIN:
            raise ValueError(
                f"{v:g} is below {GATE_PROBABILITY_MIN:.3g}, where the gate's chi-square threshold "
                "underflows (it would read as no gate, though such a gate rejects every measurement); "
                f"give at least {GATE_PROBABILITY_MIN:.3g}, or null for no gate"
            )
        return v
