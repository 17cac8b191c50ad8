"""The vehicle at one propeller speed: eq. (19) and the Euler model (20)-(21) as objects,
and the trim (the operating point "origin" of eq. 25)."""

from __future__ import annotations

import math

import numpy as np

from . import equations as _eq
from .params import VehicleParams, pack_params
from .state import IQ, IU, IW, NX, STATE_NAMES, STATE_UNITS


class Dynamics:
    """Continuous dynamics ``x_dot = f(x, beta, xi)`` (eq. 19) and analytic Jacobians.

    ``nu`` (propeller speed, rev/s) is fixed at construction; the floor term of
    eq. (16) is ``C_f x_f`` with ``C_f = 1`` and eq. (13) reads
    ``x_f_dot = -x_f / tau_f + sigma_f sqrt(2 / tau_f) xi`` (``tau_f = inf`` and
    ``sigma_f = 0`` give a floor that keeps its current slope rate). The arithmetic
    is in :mod:`auvsim.vehicle.equations`.
    """

    compiled = True  # the compiled kernels of auvsim.vehicle.equations take ``P``
    nx = NX
    names, units = STATE_NAMES, STATE_UNITS

    def __init__(self, p: VehicleParams, nu: float, tau_f: float = 20.0, sigma_f: float = 0.0):
        self.p = p
        self.nu = float(nu)
        self.P = pack_params(p, self.nu, tau_f, sigma_f)
        self._jr = np.zeros((3, 4))
        self._out = np.zeros(NX)

    def surge_force(self, u: float) -> float:
        """Net surge force [N] at ``(u, w, q, beta) = (u, 0, 0, 0)`` (zero at trim)."""
        return float(_eq.forces(self.P, float(u), 0.0, 0.0, 0.0, self._jr, False)[0])

    def f(self, x, beta: float, xi: float = 0.0, out: np.ndarray | None = None) -> np.ndarray:
        """``x_dot`` of eq. (19) at state ``x`` (6,), rudder ``beta`` and floor noise ``xi``."""
        if out is None:
            out = np.empty(NX)
        return _eq.f_cont(self.P, np.asarray(x, dtype=float), float(beta), float(xi), out, self._jr)

    def jacobians(self, x, beta: float, A: np.ndarray | None = None, B: np.ndarray | None = None):
        """Continuous Jacobians ``A = df/dx`` (6, 6) and ``B = df/dbeta`` (6,) at ``xi = 0``."""
        A = np.zeros((NX, NX)) if A is None else A
        B = np.zeros(NX) if B is None else B
        _eq.jac_cont(self.P, np.asarray(x, dtype=float), float(beta), A, B, self._jr)
        return A, B

    def casadi_f(self, ca, x, beta, xi=0.0):
        """Symbolic ``x_dot`` (:func:`auvsim.vehicle.symbolic.casadi_f`) for NMPC."""
        from .symbolic import casadi_f

        return casadi_f(ca, self.P, x, beta, xi)

    def trim_residual(self, x_trim: np.ndarray) -> str:
        """Why ``x_trim`` with beta = 0 is not an equilibrium of eq. (1), or "" (see :func:`trim_residual`)."""
        return trim_residual(self.p, self.nu, float(x_trim[IU]))

    def euler_step(self, x, beta: float, h: float, out: np.ndarray | None = None) -> np.ndarray:
        """``x_{k+1} = x_k + h f(x_k, beta_k, 0)`` (eqs. 20-21)."""
        out = np.empty(NX) if out is None else out
        A, B = np.empty((NX, NX)), np.empty(NX)
        _eq.euler_step_jac(self.P, np.asarray(x, dtype=float), float(beta), float(h), out, A, B, self._jr)
        return out

    def euler_jacobians(self, x, beta: float, h: float, A=None, B=None):
        """Jacobians of :meth:`euler_step`: ``I + h df/dx`` and ``h df/dbeta`` (eq. 27)."""
        A = np.zeros((NX, NX)) if A is None else A
        B = np.zeros(NX) if B is None else B
        _eq.euler_step_jac(self.P, np.asarray(x, dtype=float), float(beta), float(h), self._out, A, B, self._jr)
        return A, B


def trim_propeller(p: VehicleParams, u0: float) -> float:
    """Propeller speed nu [rev/s] that balances surge drag at ``u0`` with beta = w = q = 0."""
    from scipy.optimize import brentq

    if u0 <= 0:
        raise ValueError("cruise speed must be > 0")

    def surge_force(nu):
        return Dynamics(p, nu, tau_f=math.inf).surge_force(u0)

    hi = 1.0
    while surge_force(hi) <= 0:
        hi *= 2.0
        if hi > 1e4:
            raise ValueError(f"no propeller speed up to 1e4 rev/s reaches {u0} m/s")
    return brentq(surge_force, 0.0, hi, xtol=1e-12, rtol=1e-14)


TRIM_TOL = 1e-6  # |w_dot| [m/s^2] and |q_dot| [rad/s^2] at the trim


def trim_residual(p: VehicleParams, nu: float, u0: float) -> str:
    """Why the trim (u = u0, w = q = beta = 0, propeller at ``nu``) is not an equilibrium of
    eq. (1), or "" if it is (|w_dot|, |q_dot| <= :data:`TRIM_TOL`). Surge is balanced by ``nu``;
    heave and pitch need ``D_h[w, u] = D_h[q, u] = 0`` (and a symmetric rudder)."""
    f = Dynamics(p, nu, tau_f=math.inf).f(trim_state(u0), 0.0)
    bad = [f"{n} = {v:.3g}" for n, v in (("w_dot", f[IW]), ("q_dot", f[IQ])) if not abs(v) <= TRIM_TOL]
    return ", ".join(bad)


def trim_state(u0: float) -> np.ndarray:
    """The operating point ("origin" of eq. 25): cruise surge, everything else zero."""
    x = np.zeros(NX)
    x[IU] = u0
    return x
