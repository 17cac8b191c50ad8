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

Every Jacobian is CasADi's automatic derivative of the same expressions: the Euler model of
eqs. (20)-(21) and its Jacobians (eq. 27), the RK4 model of the plant's sub-steps and the
Jacobian of the whole step (the EKF's ``rk4``), and the plant's RK4 period with the
earth-frame position. Everything is evaluated through CasADi functions built once.
"""

from __future__ import annotations

import math
import types

import numpy as np

from .params import filter_coefficients
from .state import IK, ITH, IU, IW, IXF, STATE_NAMES

ROLES = ("u", "w", "q")  # the body velocities a model has as states or holds constant
PAPER_STATES = STATE_NAMES  # (u, w, q, theta, kappa, x_f): positions 0..5 for every model


def _namespace(ca) -> types.SimpleNamespace:
    """The math a model's ``rates`` may use, on CasADi expressions."""
    return types.SimpleNamespace(sin=ca.sin, cos=ca.cos, sqrt=ca.sqrt, asin=ca.asin, atan2=ca.atan2, fabs=ca.fabs,
                                 fmin=ca.fmin, fmax=ca.fmax, if_else=ca.if_else, tanh=ca.tanh, exp=ca.exp,
                                 pi=math.pi)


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
    rates = model.rates(_namespace(ca), params, s, ca.SX.sym("input"))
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


class ComposedDynamics:
    """The continuous dynamics ``x_dot = f(x, input, xi)`` of a vehicle model composed with the
    paper's states (see the module docstring), with the interface of
    :class:`auvsim.vehicle.dynamics.Dynamics`: :meth:`f`, :meth:`jacobians`, :meth:`euler_step`,
    :meth:`euler_jacobians`, :meth:`casadi_f`; plus :meth:`discrete_rk4` and :meth:`plant_period`.
    ``compiled`` is False: the loop steps it through these methods."""

    compiled = False
    P = None  # no packed parameter vector: nothing compiled takes this model

    def __init__(self, model, params, constants: dict, tau_f: float = 20.0, sigma_f: float = 0.0):
        import casadi as ca

        self.ca = ca
        self.model, self.params = model, params
        self.layout = lay = Layout(model, reads_absolute_pitch(model, params))
        self.floor_angle_index = lay.index.get(FLOOR_ANGLE)  # None: the equations do not read the pitch
        self.nx, self.names, self.units = lay.nx, lay.names, lay.units
        self.constants = {r: float(constants[r]) for r in lay.constant_roles}
        self.a_f, self.b_f = filter_coefficients(tau_f, sigma_f)
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u")
        xi = ca.SX.sym("xi")
        ts = ca.SX.sym("floor_angle")
        f = self.casadi_f(ca, x, u, xi, ts)
        f0 = ca.substitute(f, ca.vertcat(xi, ts), ca.DM.zeros(2))
        self._f = ca.Function("f", [x, u, xi], [ca.substitute(f, ts, 0.0)])
        self._jac = ca.Function("jacobians", [x, u], [ca.jacobian(f0, x), ca.jacobian(f0, u)])
        h = ca.SX.sym("h")
        xe = x + h * f0
        self._euler = ca.Function("euler", [x, u, h], [xe, ca.jacobian(xe, x), ca.jacobian(xe, u)])
        self._sym = (x, u, xi, ts, f)
        self._f0 = ca.Function("f0", [x, u], [f0])  # xi = 0, floor angle 0: the internal model
        self._made = {}  # the functions made on first use, by what they are for: rollout, rk4, plant

    # -- the model on symbols ------------------------------------------------------------------
    def casadi_f(self, ca, x, u, xi=0.0, floor_angle=0.0):
        """Symbolic ``x_dot`` for the CasADi vector ``x`` (nx) and input ``u``; the model's rates
        see the absolute pitch ``theta + theta*``, theta* the state :data:`FLOOR_ANGLE` where the
        layout has it, else ``floor_angle`` (the plant's; 0 in the internal model, which then
        does not need it)."""
        lay = self.layout
        s = {n: x[i] for i, n in enumerate(lay.names)}
        for r, v in self.constants.items():
            s[r] = v
        inner = dict(s)
        inner["theta"] = s["theta"] + (s[FLOOR_ANGLE] if FLOOR_ANGLE in s else floor_angle)
        rates = self.model.rates(_namespace(ca), self.params, inner, u)
        missing = [st.name for st in self.model.states if st.name not in rates]
        if missing:
            raise ValueError(f"vehicle model {self.model.name!r}: rates() gave no derivative of {', '.join(missing)}")
        out = [None] * lay.nx
        for r in ROLES:
            out[lay.index[r]] = rates[r] if r in rates and r not in self.constants else 0.0
        th = s["theta"]
        out[ITH] = s["q"] + s["x_f"]
        out[IK] = s["u"] * ca.sin(th) - s["w"] * ca.cos(th)
        out[IXF] = self.a_f * s["x_f"] + self.b_f * xi
        for n in lay.extras:
            out[lay.index[n]] = -s["x_f"] if n == FLOOR_ANGLE else rates[n]  # theta*_dot = -x_f (eq. 15)
        return ca.vertcat(*out)

    # -- numbers ------------------------------------------------------------------------------
    def f(self, x, beta: float, xi: float = 0.0, out: np.ndarray | None = None) -> np.ndarray:
        """``x_dot`` at state ``x``, input ``beta`` and floor noise ``xi`` (floor angle 0)."""
        v = np.asarray(self._f(np.asarray(x, dtype=float), float(beta), float(xi))).reshape(self.nx)
        if out is None:
            return v
        out[:] = v
        return out

    def jacobians(self, x, beta: float, A=None, B=None):
        """Continuous Jacobians ``df/dx`` (nx, nx) and ``df/du`` (nx,) at ``xi = 0``."""
        Ad, Bd = self._jac(np.asarray(x, dtype=float), float(beta))
        return _into(A, np.asarray(Ad)), _into(B, np.asarray(Bd).reshape(self.nx))

    def euler_step(self, x, beta: float, h: float, out=None) -> np.ndarray:
        """``x + h f(x, beta, 0)`` (eqs. 20-21)."""
        xe, _, _ = self._euler(np.asarray(x, dtype=float), float(beta), float(h))
        return _into(out, np.asarray(xe).reshape(self.nx))

    def euler_jacobians(self, x, beta: float, h: float, A=None, B=None):
        """``I + h df/dx`` and ``h df/du`` (eq. 27)."""
        _, Ad, Bd = self._euler(np.asarray(x, dtype=float), float(beta), float(h))
        return _into(A, np.asarray(Ad)), _into(B, np.asarray(Bd).reshape(self.nx))

    def euler_all(self, x, beta: float, h: float):
        """``(x+, A, B)`` of the Euler model from one evaluation (the LTV rollout's step)."""
        xe, Ad, Bd = self._euler(x, beta, h)
        return np.asarray(xe).reshape(self.nx), np.asarray(Ad), np.asarray(Bd).reshape(self.nx)

    def rollout(self, N: int, h: float):
        """The function ``(x0, beta*) -> (xnom, A, B)`` of the LTV linearisation (steps 2-3 of
        algorithm 4.1): the Euler model rolled out from ``x0`` along ``beta*`` (N,) and its
        Jacobians at every point, one CasADi call (the Euler step mapped with its state carried:
        the same numbers as N calls of :meth:`euler_all`). ``xnom`` is (N + 1, nx), ``A`` (N, nx,
        nx), ``B`` (N, nx)."""
        key = ("rollout", int(N), float(h))
        if key not in self._made:
            roll = self._euler.mapaccum("rollout", int(N))
            hs = np.full(int(N), float(h))
            nx = self.nx

            def run(x0, bnom):
                X, A, B = roll(x0, bnom, hs)
                xnom = np.empty((int(N) + 1, nx))
                xnom[0] = x0
                xnom[1:] = np.asarray(X).T
                return xnom, np.asarray(A).reshape(nx, int(N), nx).transpose(1, 0, 2), np.asarray(B).T

            self._made[key] = run
        return self._made[key]

    def discrete_rk4(self, h: float, n: int):
        """The function ``(x, u) -> (x+, Phi)``: ``n`` RK4 sub-steps of ``h`` (input held,
        ``xi = 0``) and the Jacobian of the whole step (the EKF's ``rk4`` model)."""
        key = ("rk4", float(h), int(n))
        if key not in self._made:
            ca = self.ca
            x, u = self._sym[:2]
            f0 = self._f0
            xs = x
            for _ in range(int(n)):
                k1 = f0(xs, u)
                k2 = f0(xs + 0.5 * h * k1, u)
                k3 = f0(xs + 0.5 * h * k2, u)
                k4 = f0(xs + h * k3, u)
                xs = xs + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            self._made[key] = ca.Function("rk4", [x, u], [xs, ca.jacobian(xs, x)])
        return self._made[key]

    def plant_period(self, dt: float, substeps: int):
        """The function ``(z, u, xi) -> z+``: one control period of the plant state ``z = (x, X, Z,
        theta*)`` (nx + 3) by ``substeps`` RK4 steps with the floor noise ``xi`` held, for a floor
        whose ``x_f`` obeys eq. (13)."""
        key = ("plant", float(dt), int(substeps))
        if key not in self._made:
            ca = self.ca
            dz = self.plant_derivative()
            z = ca.SX.sym("z", self.nx + 3)
            u = ca.SX.sym("u")
            xi = ca.SX.sym("xi")
            h = float(dt) / int(substeps)
            zs = z
            for _ in range(int(substeps)):
                k1 = dz(zs, u, xi)
                k2 = dz(zs + 0.5 * h * k1, u, xi)
                k3 = dz(zs + 0.5 * h * k2, u, xi)
                k4 = dz(zs + h * k3, u, xi)
                zs = zs + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            self._made[key] = ca.Function("plant", [z, u, xi], [zs])
        return self._made[key]

    def plant_derivative(self):
        """The function ``(z, u, xi) -> z_dot`` of the plant state ``z = (x, X, Z, theta*)``:
        the model with the absolute pitch, X and Z (up) by eq. (2), ``theta*_dot = -x_f``."""
        if "plant_deriv" not in self._made:
            ca = self.ca
            nx = self.nx
            z = ca.SX.sym("z", nx + 3)
            u = ca.SX.sym("u")
            xi = ca.SX.sym("xi")
            x = z[:nx]
            thc = x[ITH] + z[nx + 2]
            uu = self.constants.get("u", x[IU])
            ww = self.constants.get("w", x[IW])
            fx = self.casadi_f(ca, x, u, xi, z[nx + 2])
            dz = ca.vertcat(fx, uu * ca.cos(thc) + ww * ca.sin(thc), uu * ca.sin(thc) - ww * ca.cos(thc), -x[IXF])
            self._made["plant_deriv"] = ca.Function("plant_deriv", [z, u, xi], [dz])
        return self._made["plant_deriv"]

    def trim_residual(self, x_trim: np.ndarray, tol: float = 1e-6) -> str:
        """Why ``x_trim`` with input 0 is not an equilibrium of the model's own states, or ""."""
        fx = self.f(x_trim, 0.0)
        lay = self.layout
        bad = [f"{n}_dot = {fx[lay.index[n]]:.3g}" for n in (s.name for s in self.model.states)
               if not abs(fx[lay.index[n]]) <= tol]
        return ", ".join(bad)


def _into(out, value):
    if out is None:
        return np.array(value, dtype=float)
    out[...] = value
    return out


def trim_state_of(layout: Layout, constants: dict, cruise_speed_mps: float) -> np.ndarray:
    """The operating point of a composed model: its constant roles at their values, the surge
    speed (a state or a constant) at the cruise speed, everything else zero."""
    x = np.zeros(layout.nx)
    x[IU] = cruise_speed_mps
    for r, v in constants.items():
        x[layout.index[r]] = v
    return x


__all__ = ["ComposedDynamics", "Layout", "ROLES", "filter_coefficients", "reads_absolute_pitch", "trim_state_of"]
