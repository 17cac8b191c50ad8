"""A vehicle model's dynamics at one set of parameters, through its generated kernels, and the trim.

:class:`Dynamics` is the one implementation of ``x_dot = f(x, input, xi)`` (eq. 19, for any model's
composed state, :mod:`auvsim.vehicle.composed`), its Jacobians and the Euler model of eqs.
(20)-(21). Its arithmetic is the model's generated kernels (:mod:`auvsim.vehicle.codegen`); what the
compiled loop takes is :attr:`Dynamics.vm` ``= (P, fns)``, the parameter vector and the kernels'
addresses, which the plant, the EKF and the LTV linearisation call (:mod:`auvsim.core.fnptr`).
"""

from __future__ import annotations

import math

import numpy as np

from ..core.fnptr import call
from ..core.jit import kernel
from . import codegen
from .codegen import K_CONT, K_EULER
from .composed import FLOOR_ANGLE, Layout, compose, constant_roles
from .params import filter_coefficients
from .state import IU


@kernel
def model_cont(vm, x, beta, xi, f, A, B):
    """The model's ``cont`` kernel: ``f(x, beta, xi)`` into ``f`` (nx,), ``df/dx`` into ``A`` (nx, nx)
    and ``df/dbeta`` into ``B`` (nx,) at ``xi = 0``."""
    P, fns = vm
    call(fns[K_CONT], (P, x, beta, xi, f, A, B))


@kernel
def model_euler(vm, x, beta, h, xp, A, B):
    """The model's ``euler`` kernel: ``x + h f(x, beta, 0)`` into ``xp``, ``I + h df/dx`` into ``A``,
    ``h df/dbeta`` into ``B`` (eq. 27)."""
    P, fns = vm
    call(fns[K_EULER], (P, x, beta, h, xp, A, B))


def _c(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64)


class Dynamics:
    """The continuous dynamics of a vehicle ``model`` with parameters ``params`` composed with the
    paper's states: ``constants`` gives the values of the roles the model holds constant (the
    DSRV's surge), ``tau_f``, ``sigma_f`` the floor filter of eq. (13) (``tau_f = inf``,
    ``sigma_f = 0``: a floor that keeps its slope rate). ``nx``, ``names``, ``units``: the state
    vector; ``floor_angle_index``: where the floor angle theta* is a state (None: the model's
    equations do not read the absolute pitch). Changing the parameters makes a new ``P``, never
    new code."""

    def __init__(self, model, params, constants: dict | None = None, tau_f: float = 20.0, sigma_f: float = 0.0):
        roles = constant_roles(model)
        self.model, self.params = model, params
        self.module = mod = codegen.generated_module(model, params, roles)
        self.nx, self.names, self.units = mod.NX, tuple(mod.NAMES), tuple(mod.UNITS)
        self.floor_angle_index = mod.FLOOR_ANGLE_INDEX
        self.layout = Layout(model, self.floor_angle_index is not None)
        constants = constants or {}
        self.constants = {r: float(constants.get(r, 0.0)) for r in roles}
        self.tau_f, self.sigma_f = float(tau_f), float(sigma_f)
        self.a_f, self.b_f = filter_coefficients(tau_f, sigma_f)
        self.P = codegen.parameter_vector(mod, params, self.a_f, self.b_f, self.constants)
        self.fns = mod.ADDRESSES
        self.vm = (self.P, self.fns)  # what the compiled loop takes
        self.nu = float(getattr(params, "nu", math.nan))  # the propeller speed [rev/s], for a model that has one
        n = self.nx
        self._f, self._A, self._B = np.zeros(n), np.zeros((n, n)), np.zeros(n)

    def with_floor(self, tau_f: float, sigma_f: float) -> Dynamics:
        """The same vehicle with another floor filter (the same generated kernels)."""
        return Dynamics(self.model, self.params, self.constants, tau_f, sigma_f)

    def f(self, x, beta: float, xi: float = 0.0, out: np.ndarray | None = None) -> np.ndarray:
        """``x_dot`` at state ``x`` (nx,), input ``beta`` and floor noise ``xi`` (floor angle 0)."""
        f = np.empty(self.nx) if out is None else out
        model_cont(self.vm, _c(x), float(beta), float(xi), f, self._A, self._B)
        return f

    def jacobians(self, x, beta: float, A: np.ndarray | None = None, B: np.ndarray | None = None):
        """Continuous Jacobians ``df/dx`` (nx, nx) and ``df/dbeta`` (nx,) at ``xi = 0``."""
        A = np.zeros((self.nx, self.nx)) if A is None else A
        B = np.zeros(self.nx) if B is None else B
        model_cont(self.vm, _c(x), float(beta), 0.0, self._f, A, B)
        return A, B

    def euler_step(self, x, beta: float, h: float, out: np.ndarray | None = None) -> np.ndarray:
        """``x_{k+1} = x_k + h f(x_k, beta_k, 0)`` (eqs. 20-21); ``out`` may not alias ``x``."""
        out = np.empty(self.nx) if out is None else out
        model_euler(self.vm, _c(x), float(beta), float(h), out, self._A, self._B)
        return out

    def euler_jacobians(self, x, beta: float, h: float, A=None, B=None):
        """Jacobians of :meth:`euler_step`: ``I + h df/dx`` and ``h df/dbeta`` (eq. 27)."""
        A = np.zeros((self.nx, self.nx)) if A is None else A
        B = np.zeros(self.nx) if B is None else B
        model_euler(self.vm, _c(x), float(beta), float(h), self._f, A, B)
        return A, B

    def casadi_f(self, ca, x, beta, xi=0.0):
        """Symbolic ``x_dot`` for CasADi expressions ``x`` (nx) and ``beta`` (NMPC): the same
        composition the kernels were generated from, on this vehicle's numbers."""
        return compose(ca, self.model, self.params, self.layout, self.constants, self.a_f, self.b_f, x, beta, xi, 0.0)

    def trim_residual(self, x_trim: np.ndarray, tol: float = 1e-6) -> str:
        """Why ``x_trim`` with input 0 is not an equilibrium of the model's own states (``|rate| <=
        tol``), or ""."""
        fx = self.f(x_trim, 0.0)
        idx = self.layout.index
        bad = [f"{n}_dot = {fx[idx[n]]:.3g}" for n in (s.name for s in self.model.states) if not abs(fx[idx[n]]) <= tol]
        return ", ".join(bad)


TRIM_TOL = 1e-6  # |rate| of each of the model's own states at the trim [SI units per s]


def trim_state_of(dyn: Dynamics, cruise_speed_mps: float) -> np.ndarray:
    """The operating point ("origin" of eq. 25): the constant roles at their values, the surge
    speed (a state or a constant) at the cruise speed, everything else zero."""
    x = np.zeros(dyn.nx)
    x[IU] = cruise_speed_mps
    for r, v in dyn.constants.items():
        x[dyn.layout.index[r]] = v
    return x


def trimmed(model, params, cruise_speed_mps: float):
    """The model's parameters at the operating point: ``model.trim(params, cruise_speed_mps,
    surge_rate)`` where the model sets one (the REMUS 100's propeller speed), else ``params``;
    raises ValueError from the model's trim. Remembered across processes
    (:mod:`auvsim.vehicle.trimcache`)."""
    if model.trim is None:
        return params
    from .trimcache import remembered

    constants = {"u": cruise_speed_mps, "w": 0.0, "q": 0.0}

    def surge_rate(p) -> float:
        d = Dynamics(model, p, constants, math.inf, 0.0)
        return float(d.f(trim_state_of(d, cruise_speed_mps), 0.0)[IU])

    generated = codegen.generated_module(model, params, constant_roles(model)).__name__
    return remembered(
        model, params, cruise_speed_mps, generated, lambda: model.trim(params, cruise_speed_mps, surge_rate)
    )


__all__ = ["Dynamics", "FLOOR_ANGLE", "TRIM_TOL", "model_cont", "model_euler", "trim_state_of", "trimmed"]
