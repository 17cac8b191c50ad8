"""The vehicle's equations on CasADi symbols, from the same source as the compiled kernels.

:func:`casadi_f` runs the *uncompiled code objects* of
:func:`auvsim.vehicle.equations.forces` and :func:`~auvsim.vehicle.equations.derivatives`
with two names rebound: ``math`` (sin, cos, sqrt, asin from CasADi) and
``incidence`` (eq. 4 with ``if_else`` instead of a branch on the state). No
formula is written a second time, so the NMPC model cannot drift from the plant
and the linear MPC's model. CasADi is imported by the caller.
"""

from __future__ import annotations

import types

from ..core.jit import python_of
from . import equations as _eq
from .state import IU, IW, IQ, NX


def _symbolic_namespace(m) -> dict:
    """The globals of :mod:`auvsim.vehicle.equations` with the numeric primitives replaced by
    those of the math namespace ``m`` (CasADi's: ``sin``, ``cos``, ``sqrt``, ``asin``, ``fmin``,
    ``fmax``, ``if_else``)."""
    math_ns = types.SimpleNamespace(sin=m.sin, cos=m.cos, sqrt=m.sqrt, asin=m.asin)

    def incidence(u, w):  # eq. (4): eps = asin(w / V), 0 at rest; derivatives come from CasADi's AD
        V2 = u * u + w * w
        V = m.sqrt(m.fmax(V2, 1e-24))
        eps = m.if_else(V2 > 1e-12, m.asin(m.fmin(1.0, m.fmax(-1.0, w / V))), 0.0)
        return eps, 0.0, 0.0

    ns = dict(vars(_eq))
    ns.update(math=math_ns, incidence=incidence)
    return ns


def _retarget(fn, ns: dict):
    py = python_of(fn)
    return types.FunctionType(py.__code__, ns, py.__name__, py.__defaults__, py.__closure__)


def _run(m, P, xs, beta, xi):
    ns = _symbolic_namespace(m)
    forces = _retarget(_eq.forces, ns)
    derivatives = _retarget(_eq.derivatives, ns)
    P = [float(v) for v in P]
    r0, r1, r2 = forces(P, xs[IU], xs[IW], xs[IQ], beta, None, False)
    out = [None] * NX
    derivatives(P, xs, r0, r1, r2, xi, out)
    return out


def body_rates(m, P, u, w, q, beta):
    """``(u_dot, w_dot, q_dot)`` of eq. (1) on the math namespace ``m`` (the remus100 model's
    ``rates`` for :mod:`auvsim.vehicle.composed`)."""
    return tuple(_run(m, P, [u, w, q, 0.0, 0.0, 0.0], beta, 0.0)[:3])


def casadi_f(ca, P, x, beta, xi=0.0):
    """Symbolic ``x_dot = f(x, beta, xi)`` (eq. 19) for CasADi expressions ``x`` (6) and ``beta``,
    with the numeric parameter vector ``P`` of :func:`auvsim.vehicle.params.pack_params`."""
    return ca.vertcat(*_run(ca, P, [x[i] for i in range(NX)], beta, xi))
