"""Any vehicle model's equations composed with the paper's states, differentiated by CasADi.

A vehicle model (:class:`auvsim.vehicle.models.VehicleModel`) declares its own states and its
``rates``: the time derivatives of those states, written once on a math namespace (here
CasADi's). auvsim composes them with the vertical-plane kinematics and the states the paper
adds, in one layout for every vehicle::

    x = (u, w, q, theta, kappa, x_f, <the model's other states>)

``u``, ``w``, ``q`` (surge, heave, pitch rate; body frame, z down, q nose up) are the model's
states where it has them; a model that holds one of them constant (the DSRV's surge) declares
its value and auvsim carries it with a zero rate. ``theta`` is the pitch relative to the floor
(eq. 15, ``theta_dot = q + x_f``), ``kappa`` the tracking error (eq. 17, ``kappa_dot = u sin theta
- w cos theta``), ``x_f`` the floor filter (eq. 13); the model's other states (actuators) follow.
The model's ``rates`` see the absolute pitch ``theta + theta*``. Where they depend on it (a
hydrostatic restoring moment, as the DSRV's) the floor angle theta* is a state too, ``theta_floor``
after ``x_f`` (``theta*_dot = -x_f``): without it the internal model (MPC, EKF) would see the
restoring moment of the wrong pitch whenever the floor slopes (docs/vehicles.md measures this).

Every Jacobian is CasADi's automatic derivative of the same expressions, compiled into the
model's generated kernels (:mod:`auvsim.vehicle.codegen`); :func:`compose` is the composition,
on numbers (NMPC) or on symbols (the generator).
"""

from __future__ import annotations

import math
import types
from collections.abc import Mapping

from .params import filter_coefficients
from .state import IK, ITH, IXF, STATE_NAMES

ROLES = ("u", "w", "q")  # the body velocities a model has as states or holds constant
PAPER_STATES = STATE_NAMES  # (u, w, q, theta, kappa, x_f): positions 0..5 for every model


def _namespace(ca) -> types.SimpleNamespace:
    """The math a model's ``rates`` may use, on CasADi expressions."""
    return types.SimpleNamespace(
        sin=ca.sin,
        cos=ca.cos,
        sqrt=ca.sqrt,
        asin=ca.asin,
        atan2=ca.atan2,
        fabs=ca.fabs,
        fmin=ca.fmin,
        fmax=ca.fmax,
        if_else=ca.if_else,
        tanh=ca.tanh,
        exp=ca.exp,
        pi=math.pi,
    )


class ModelCodeError(ValueError):
    """A vehicle model whose equations cannot be turned into compiled code; the message names the
    model and the construct."""


def model_rates(ca, model, params, s: dict, u) -> dict:
    """``model.rates(m, params, s, u)``, checked against the model's contract: a mapping with a
    derivative of each of its declared states and no other key, each a number or a CasADi
    expression; anything else is a ``ModelCodeError`` naming the model, its module and what
    ``rates`` returned (exit 2 before the run)."""
    from numbers import Real

    rates = model.rates(_namespace(ca), params, s, u)
    module = getattr(model.rates, "__module__", None) or "?"
    who = f"vehicle model {model.name!r} (module {module}): rates(m, p, s, u)"
    declared = [st.name for st in model.states]
    if not isinstance(rates, Mapping):
        raise ModelCodeError(
            f"{who} returned a {type(rates).__name__}; expected a mapping of each of its states "
            f"({', '.join(declared)}) to its derivative"
        )
    extra = [k for k in rates if k not in declared]
    if extra:
        raise ModelCodeError(
            f"{who} returned the key(s) {', '.join(map(repr, extra))}, not among its declared states "
            f"({', '.join(declared)})"
        )
    missing = [n for n in declared if n not in rates]
    if missing:
        raise ModelCodeError(f"{who} gave no derivative of {', '.join(missing)}")
    for k, v in rates.items():
        if isinstance(v, (str, bytes, bool)) or not isinstance(v, (Real, ca.SX, ca.MX, ca.DM)):
            raise ModelCodeError(
                f"{who} returned {k} = {v!r:.60} (a {type(v).__name__}); expected a number or an "
                "expression of the math namespace"
            )
    return rates


FLOOR_ANGLE = "theta_floor"  # the floor angle theta* [rad], a state of models whose equations read the absolute pitch


def reads_absolute_pitch(model, params) -> bool:
    """Whether the model's ``rates`` depend on the (absolute) pitch: a restoring moment, as the
    DSRV's. Then the floor angle theta* is a state of its composed model (the internal model needs
    it: ``theta + theta*`` is the pitch the hydrostatics see; the paper's theta is relative to the
    floor). Found from the equations themselves (CasADi's dependency test)."""
    import casadi as ca

    th = ca.SX.sym("theta")
    s = {n: ca.SX.sym(n) for n in ("u", "w", "q", "kappa", "x_f") + tuple(q.name for q in model.states)}
    s["theta"] = th
    rates = model_rates(ca, model, params, s, ca.SX.sym("input"))
    return any(ca.depends_on(ca.SX(v), th) for v in rates.values() if isinstance(v, ca.SX))


class Layout:
    """The composed state vector of a vehicle model: names, units, and which roles it holds constant.
    ``floor_angle``: the floor angle theta* is a state (:func:`reads_absolute_pitch`), after x_f."""

    def __init__(self, model, floor_angle: bool = False):
        own = [s.name for s in model.states]  # placed by name: their order in the model does not matter
        self.extras = ((FLOOR_ANGLE,) if floor_angle else ()) + tuple(n for n in own if n not in ROLES)
        self.names = PAPER_STATES + self.extras
        self.constant_roles = tuple(r for r in ROLES if r not in own)
        units = {"u": "m/s", "w": "m/s", "q": "rad/s", "theta": "rad", "kappa": "m", "x_f": "rad/s", FLOOR_ANGLE: "rad"}
        units.update({s.name: s.unit for s in model.states})
        self.units = tuple(units[n] for n in self.names)
        self.nx = len(self.names)
        self.index = {n: i for i, n in enumerate(self.names)}


def compose(ca, model, params, layout: Layout, constants: dict, a_f, b_f, x, u, xi=0.0, floor_angle=0.0):
    """``x_dot`` of the composed model (see the module docstring) for the CasADi vector ``x``
    (nx) and input ``u``: the model's ``rates`` for ``params`` (numbers, or symbols:
    :mod:`auvsim.vehicle.codegen`) with the roles it holds constant at ``constants``, the paper's
    kinematics, and the floor filter ``x_f_dot = a_f x_f + b_f xi`` (eq. 13). The rates see the
    absolute pitch ``theta + theta*``, theta* the state :data:`FLOOR_ANGLE` where the layout has it,
    else ``floor_angle`` (the plant's; 0 in the internal model, which then does not need it)."""
    lay = layout
    s = {n: x[i] for i, n in enumerate(lay.names)}
    for r, v in constants.items():
        s[r] = v
    inner = dict(s)
    inner["theta"] = s["theta"] + (s.get(FLOOR_ANGLE, floor_angle))
    rates = model_rates(ca, model, params, inner, u)
    out = [None] * lay.nx
    for r in ROLES:
        out[lay.index[r]] = rates[r] if r in rates and r not in constants else 0.0
    th = s["theta"]
    out[ITH] = s["q"] + s["x_f"]
    out[IK] = s["u"] * ca.sin(th) - s["w"] * ca.cos(th)
    out[IXF] = a_f * s["x_f"] + b_f * xi
    for n in lay.extras:
        out[lay.index[n]] = -s["x_f"] if n == FLOOR_ANGLE else rates[n]  # theta*_dot = -x_f (eq. 15)
    return ca.vertcat(*out)


def constant_roles(model) -> tuple[str, ...]:
    """The body velocities (``u``, ``w``, ``q``) a model holds constant: those not among its states."""
    own = {s.name for s in model.states}
    return tuple(r for r in ROLES if r not in own)


__all__ = ["FLOOR_ANGLE", "Layout", "ROLES", "compose", "constant_roles", "filter_coefficients", "reads_absolute_pitch"]
