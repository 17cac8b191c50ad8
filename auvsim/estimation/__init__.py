"""State estimation (step 1 of algorithm 4.1): the EKF, its algebra, its set-up from a scenario,
the per-step flag bits, and the registry of estimators.

An estimator is one module with a class, a pydantic spec for its ``estimator:`` block (a
subclass of :class:`~auvsim.estimation.spec.EstimatorSpecBase` with ``kind: Literal["name"]``)
and a factory ``(spec, ctx) -> estimator`` (``ctx`` an :class:`EstimatorContext`; None: the
controller sees the true state); one :func:`register` line makes it known to the scenario
schema and to the builder. What the loop asks of an estimator: ``x`` (6,) the estimate, ``cov``
(6, 6) its covariance, ``nis`` (1,) the last update's normalised innovation squared,
``step_flags(beta, y) -> int`` one step (predict with the last input, update with ``y``; the
flag bits of :mod:`auvsim.estimation.flags`), ``nees(x_true) -> float``; optionally
``start(x_true, y, sensor_names, rng)`` (the initial estimate from the first reading),
``warm_up(y)`` (compile its kernels, its state restored), ``compiled()`` (its compiled form, see
:class:`auvsim.estimation.ekf.CompiledEKF`) and ``nees_arrays()``.
Importing the package loads the flags and specs only; the filter loads when built.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..core import registry
from ..core.lazy import lazy_attributes
from .flags import ESTIMATOR_FLAGS, FLAG_GATED, FLAG_NOT_FINITE, FLAG_REJECTED, FLAG_REPAIRED
from .spec import EKFSpec, EstimatorSpecBase, TruthSpec


@dataclass(frozen=True)
class EstimatorContext:
    """What an estimator is built from besides its spec: the scenario, the internal model
    (:class:`auvsim.vehicle.Dynamics`), the sensors, the trim state and the sea floor."""

    scenario: object
    dyn: object
    sensors: object
    x_trim: object
    floor: object


EstimatorModel = registry.Model  # a registered estimator: name, spec, factory ``(spec, ctx) -> estimator``
ESTIMATORS: dict[str, EstimatorModel] = {}


def register(name: str, spec: type, factory: Callable) -> None:
    """Make an estimator known to the scenario schema and the builder (re-registering replaces)."""
    registry.add(ESTIMATORS, EstimatorModel(name, spec, factory))


def build_estimator(spec, ctx: EstimatorContext):
    """The estimator of a validated ``estimator:`` spec (None: the true state)."""
    return ESTIMATORS[spec.kind].factory(spec, ctx)


def _ekf(spec, ctx: EstimatorContext):
    from .setup import make_ekf

    return make_ekf(ctx.scenario, ctx.dyn, ctx.sensors, ctx.x_trim, ctx.floor)


def _truth(spec, ctx: EstimatorContext):
    return None


register("ekf", EKFSpec, _ekf)
register("truth", TruthSpec, _truth)

_LAZY = {"EKF": "ekf", "make_ekf": "setup"}

__getattr__ = lazy_attributes(__name__, _LAZY)


__all__ = [
    "EKF",
    "make_ekf",
    "ESTIMATORS",
    "EstimatorModel",
    "EstimatorContext",
    "register",
    "build_estimator",
    "EstimatorSpecBase",
    "EKFSpec",
    "TruthSpec",
    "ESTIMATOR_FLAGS",
    "FLAG_GATED",
    "FLAG_NOT_FINITE",
    "FLAG_REJECTED",
    "FLAG_REPAIRED",
]
