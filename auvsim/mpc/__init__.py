"""Model predictive control (eqs. 23-30, algorithm 4.1) and the registry of controllers.

A controller is one module with a class that satisfies
:class:`~auvsim.mpc.base.Controller`, a pydantic spec for its ``controller:``
block (a subclass of :class:`~auvsim.mpc.spec.ControllerSpecBase` with
``model: Literal["name"]``) and a factory ``(spec, ctx) -> Controller``
(``ctx`` a :class:`~auvsim.mpc.base.ControllerContext`); one :func:`register`
line makes it known to the scenario schema and to the builder. A controller may
declare its compiled form (``compiled()``, see :class:`auvsim.mpc.linear.CompiledMPC`)
and a ``warm_up(x)``. QP backends have their own registry (:mod:`auvsim.mpc.backends`).
Importing this package loads the specs only; the controllers (PIQP, numba, CasADi)
load when built.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..core.lazy import lazy_attributes
from .base import STATUS_NAMES, Controller, ControllerContext, Status, StepInfo, fallback
from .cost import Cost
from .open_loop import OpenLoopSpec
from .spec import ControllerSpecBase, LinearMPCSpec, LTISpec, LTVSpec, NMPCSpec


@dataclass(frozen=True)
class ControllerModel:
    """A registered controller: its scenario spec, its factory, and what it needs installed."""

    name: str
    spec: type
    factory: Callable
    # (spec) -> None, or why it cannot run here: a message (about controller.model) or
    # (key, message) about controller.<key>
    available: Callable = lambda spec=None: None
    kernels: Callable = lambda: ()  # () -> kernels whose disk cache tells whether a run compiles first


CONTROLLERS: dict[str, ControllerModel] = {}


def register(
    name: str, spec: type, factory: Callable, available: Callable | None = None, kernels: Callable | None = None
) -> None:
    """Make a controller known to the scenario schema and the builder (re-registering replaces)."""
    from ..core import registry

    registry.add(
        CONTROLLERS,
        ControllerModel(name, spec, factory, available or (lambda spec=None: None), kernels or (lambda: ())),
    )


def build_controller(spec, ctx: ControllerContext) -> Controller:
    """The controller of a validated ``controller:`` spec (its ``available()`` checked by
    :func:`auvsim.loop.system.check` first)."""
    return CONTROLLERS[spec.model].factory(spec, ctx)


def _linear(spec, ctx):
    from .linear import MPC

    return MPC(spec, ctx)


def _nmpc(spec, ctx):
    from .nmpc import NMPC

    return NMPC(spec, ctx)


def _open_loop(spec, ctx):
    from .open_loop import OpenLoop

    return OpenLoop(spec, ctx)


def _nmpc_available(spec=None):
    from .nmpc import have_casadi

    return None if have_casadi() else "'nmpc' needs CasADi, which is not installed; pip install 'auvsim[nmpc]'"


def _linear_available(spec=None):
    from .backends import qp_available

    why = None if spec is None else qp_available(spec.qp_solver)
    return None if why is None else ("qp_solver", why)


def _linear_kernels():
    from .condensed import mpc_build

    return (mpc_build,)


register("lti", LTISpec, _linear, _linear_available, _linear_kernels)
register("ltv", LTVSpec, _linear, _linear_available, _linear_kernels)
register("nmpc", NMPCSpec, _nmpc, _nmpc_available)
register("open_loop", OpenLoopSpec, _open_loop)

__getattr__ = lazy_attributes(__name__, {"MPC": "linear"})


__all__ = [
    "CONTROLLERS",
    "ControllerModel",
    "register",
    "build_controller",
    "Controller",
    "ControllerContext",
    "ControllerSpecBase",
    "LinearMPCSpec",
    "LTISpec",
    "LTVSpec",
    "NMPCSpec",
    "Cost",
    "MPC",
    "STATUS_NAMES",
    "Status",
    "StepInfo",
    "fallback",
]
