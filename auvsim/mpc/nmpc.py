"""Nonlinear MPC baseline: eqs. (23)-(24) on the Euler model (21), solved by IPOPT via CasADi.

The same cost, input bounds, rate bound and weight, softened state bounds and
weight policy as the linear controllers (:mod:`auvsim.mpc.linear`); multiple
shooting (states and moves are variables, the model is an equality
constraint), warm-started from the shifted previous solution, with a per-step
iteration and wall-time limit. CasADi is an optional extra
(``pip install 'auvsim[nmpc]'``).

The model is the internal model's :meth:`auvsim.vehicle.dynamics.Dynamics.casadi_f`: the vehicle
model's composed equations (:mod:`auvsim.vehicle.composed`), the same source its compiled kernels
are generated from, on the run's numbers; the cost is
:class:`auvsim.mpc.cost.Cost`'s.
"""

from __future__ import annotations

from time import perf_counter as _now

import numpy as np

from ..vehicle.state import IK, ITH
from .base import Status, StepInfo, fallback
from .cost import Cost

# IPOPT return status -> auvsim status
_IPOPT_STATUS = {
    "Solve_Succeeded": Status.SOLVED,
    "Solved_To_Acceptable_Level": Status.SOLVED,
    "Feasible_Point_Found": Status.SOLVED,
    "Maximum_Iterations_Exceeded": Status.MAX_ITER_REACHED,
    "Infeasible_Problem_Detected": Status.PRIMAL_INFEASIBLE,
    "Maximum_WallTime_Exceeded": Status.TIME_LIMIT_REACHED,
    "Maximum_CpuTime_Exceeded": Status.TIME_LIMIT_REACHED,
}


def have_casadi() -> bool:
    """True if CasADi can be imported."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


class NMPC:
    """One IPOPT problem, built once per run; every step updates its bounds and parameters."""

    def __init__(self, spec, ctx):
        import casadi as ca

        dyn, dt, x_trim = ctx.dyn, ctx.dt_s, ctx.x_trim
        self.spec, self.dt, self.dyn = spec, dt, dyn
        N = self.N = spec.horizon_steps
        self.beta_max = spec.beta_max_rad
        self.cost = cost_ = Cost.from_spec(spec.weights, spec.state_bounds)
        self.rate = None if spec.beta_rate_max_radps is None else spec.beta_rate_max_radps * dt
        sb = spec.state_bounds
        self.pitch_max = sb.pitch_max_rad
        self.kappa_min = None if sb.altitude_min_m is None else sb.altitude_min_m - ctx.reference_altitude_m
        self.x_trim = x_trim.copy()
        self.info = StepInfo()
        self.phase_s = np.zeros(3)
        self.plan = np.zeros(N)
        self.tail = np.zeros(N)
        self.u_prev = 0.0

        NX = self.nx = dyn.nx
        x = ca.SX.sym("x", NX)
        b = ca.SX.sym("b")
        F = ca.Function("F", [x, b], [x + dt * dyn.casadi_f(ca, x, b)])
        X = ca.SX.sym("X", NX, N + 1)
        U = ca.SX.sym("U", N)
        ns = int(self.pitch_max is not None) + int(self.kappa_min is not None)
        S = ca.SX.sym("S", ns)
        Pc = ca.SX.sym("Pc")
        up = ca.SX.sym("u_prev")
        wd = cost_.dbeta
        cost = 0
        g, lbg, ubg = [], [], []
        for i in range(N):
            g.append(X[:, i + 1] - F(X[:, i], U[i]))
            lbg += [0.0] * NX
            ubg += [0.0] * NX
            cost += cost_.stage_state(X[:, i + 1]) + Pc * U[i] ** 2
            prev = up if i == 0 else U[i - 1]
            if wd:
                cost += wd * (U[i] - prev) ** 2
            if self.rate is not None:
                g.append(U[i] - prev)
                lbg.append(-self.rate)
                ubg.append(self.rate)
            j = 0
            if self.pitch_max is not None:
                g += [X[ITH, i + 1] - S[j], X[ITH, i + 1] + S[j]]
                lbg += [-ca.inf, -self.pitch_max]
                ubg += [self.pitch_max, ca.inf]
                j += 1
            if self.kappa_min is not None:
                g.append(X[IK, i + 1] + S[j])
                lbg.append(self.kappa_min)
                ubg.append(ca.inf)
        for j in range(ns):
            cost += cost_.slack_penalty(S[j])
        z = ca.vertcat(ca.reshape(X, -1, 1), U, S)
        nlp = {"x": z, "f": cost, "g": ca.vertcat(*g), "p": ca.vertcat(Pc, up)}
        # J of a decision vector (states, moves, slacks) at parameters (P_c, u_prev): what IPOPT minimises
        self.objective = ca.Function("objective", [z, nlp["p"]], [cost])
        ns_ = spec.nmpc
        opts = {
            "print_time": False,
            "error_on_fail": False,
            "ipopt": {
                "print_level": 0,
                "sb": "yes",
                "max_iter": ns_.max_iter,
                "max_wall_time": ns_.max_time_s,
                "tol": ns_.tol,
            },
        }
        self._solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
        self._nx_all = self.nx * (N + 1)
        nz = self._nx_all + N + ns
        self.lbx = np.full(nz, -np.inf)
        self.ubx = np.full(nz, np.inf)
        self.lbx[self._nx_all : self._nx_all + N] = -self.beta_max
        self.ubx[self._nx_all : self._nx_all + N] = self.beta_max
        self.lbx[self._nx_all + N :] = 0.0
        self.lbg, self.ubg = np.array(lbg, dtype=float), np.array(ubg, dtype=float)
        self.z0 = np.zeros(nz)
        self.lam_x = np.zeros(nz)
        self.lam_g = np.zeros(len(lbg))
        self._have_guess = False
        self.ns = ns

    def _guess(self, x_hat):
        """Warm start: the shifted previous solution, or (first step) the free response."""
        N, nxa = self.N, self._nx_all
        Xg = self.z0[:nxa].reshape(N + 1, self.nx)  # view, row i = state i (column-major reshape of X)
        if not self._have_guess:
            x = np.array(x_hat, dtype=float)
            for i in range(N + 1):
                Xg[i] = x
                x = self.dyn.euler_step(x, 0.0, self.dt)
            self.z0[nxa : nxa + N] = 0.0
        else:
            Xg[:-1] = Xg[1:].copy()
            Xg[-1] = self.dyn.euler_step(Xg[-2], 0.0, self.dt)
            Xg[0] = x_hat
            self.z0[nxa : nxa + N] = self.tail
        self.z0[nxa + N :] = 0.0

    def step(self, x_hat: np.ndarray) -> StepInfo:
        """One NMPC step from the estimate ``x_hat`` (a :class:`~auvsim.mpc.base.Controller` step)."""
        N, nxa, info = self.N, self._nx_all, self.info
        t0 = _now()
        self.tail[:-1] = self.plan[1:]
        self.tail[-1] = 0.0
        if not np.all(np.isfinite(x_hat)):
            self.phase_s[:] = 0.0
            return fallback(self, Status.NUMERICS)
        Pc = self.cost.input_weight(float(x_hat[IK]))
        info.weight = Pc
        self.lbx[: self.nx] = x_hat
        self.ubx[: self.nx] = x_hat
        self._guess(x_hat)
        t1 = _now()
        try:
            sol = self._solver(
                x0=self.z0,
                lbx=self.lbx,
                ubx=self.ubx,
                lbg=self.lbg,
                ubg=self.ubg,
                p=np.array([Pc, self.u_prev]),
                lam_x0=self.lam_x,
                lam_g0=self.lam_g,
            )
            stats = self._solver.stats()
            status = _IPOPT_STATUS.get(stats.get("return_status", ""), Status.NUMERICS)
            iters = int(stats.get("iter_count", 0))
        except RuntimeError:
            status, iters, sol = Status.EXCEPTION, 0, None
        t2 = _now()
        self.phase_s[:] = (0.0, t1 - t0, t2 - t1)
        info.status, info.iterations, info.solve_time_s = int(status), iters, t2 - t1
        if status != Status.SOLVED:
            return fallback(self, status, keep_solver_info=True)
        z = np.asarray(sol["x"]).ravel()
        self.z0[:] = z
        self.lam_x[:] = np.asarray(sol["lam_x"]).ravel()
        self.lam_g[:] = np.asarray(sol["lam_g"]).ravel()
        self._have_guess = True
        np.clip(z[nxa : nxa + N], -self.beta_max, self.beta_max, out=self.plan)
        info.beta = float(self.plan[0])
        s = z[nxa + N :]
        j = 0
        info.slack_pitch = info.slack_altitude = 0.0
        if self.pitch_max is not None:
            info.slack_pitch = max(0.0, float(s[j]))
            j += 1
        if self.kappa_min is not None:
            info.slack_altitude = max(0.0, float(s[j]))
        self.u_prev = info.beta
        return info

    def prediction(self) -> tuple[np.ndarray, np.ndarray]:
        """The last solved step's plan: the planned inputs (N,) and IPOPT's predicted states (N, nx)."""
        nxa = self.nx * (self.N + 1)
        return self.plan.copy(), self.z0[:nxa].reshape(self.N + 1, self.nx)[1:].copy()
