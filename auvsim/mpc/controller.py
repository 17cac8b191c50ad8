"""Condensed linear MPC on the paper's cost (eq. 28), LTI (eq. 25) or LTV (eqs. 26-27).

Decision variables ``z = (z_0 .. z_{N-1}, s)``: the rudder moves (LTI: ``beta_i``;
LTV: deviations ``beta_i - beta*_i`` from the shifted tail) and one slack per
softened state-bound kind. The predicted states are

    x_{i+1} = xnom_{i+1} + Gamma_i z,   i = 0 .. N-1,

with ``xnom`` the internal model's response to ``beta*`` and ``Gamma`` the
sensitivities built by the forward recursion
``Gamma_i = A_i Gamma_{i-1} + B_i e_i^T``. The cost

    sum_{i=1..N} x_i' Q x_i + sum_{i=0..N-1} P_c beta_i^2,  Q = diag(0, 0, 0, R_c, 1, 0), S = Q,

is written as ``1/2 z'Hz + c'z`` (the constant term and ``x_0`` dropped). All
arrays are allocated once; PIQP's dense solver is set up once and updated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..vehicle import IK, ITH, NX, Dynamics
from .solver import SOLVED, DenseQP


@dataclass
class StepInfo:
    """What one control step did; fields are overwritten each step (no allocation)."""

    beta: float = 0.0
    weight: float = 0.0
    status: int = 0
    iterations: int = 0
    solve_time_s: float = 0.0
    slack_pitch: float = 0.0
    slack_altitude: float = 0.0


def input_weight(spec, kappa_hat: float) -> float:
    """P_c: constant, or ``a kappa_hat^2 + b`` (eq. 30)."""
    if spec.mode == "state_dependent":
        return spec.a * kappa_hat * kappa_hat + spec.b
    return spec.Pc


class MPC:
    def __init__(self, dyn: Dynamics, spec, dt: float, x_trim: np.ndarray, reference_altitude_m: float):
        self.dyn, self.spec, self.dt = dyn, spec, dt
        self.ltv = spec.model == "ltv"
        N = self.N = spec.horizon_steps
        self.beta_max = spec.beta_max_rad
        self.x_trim = x_trim.copy()
        w = spec.weights
        self.Rc = w.Rc
        self.constant_weight = w.mode == "constant"
        self.weights = w

        self.xnom = np.zeros((N + 1, NX))
        self.bnom = np.zeros(N)
        self.plan = np.zeros(N)  # last applied plan, absolute beta
        self.A = np.zeros((N, NX, NX))
        self.B = np.zeros((N, NX))
        self.Gam = np.zeros((N, NX, N))
        self._dx = np.zeros(NX)

        sb = spec.state_bounds
        self.pitch_max = sb.pitch_max_rad
        self.kappa_min = None if sb.altitude_min_m is None else sb.altitude_min_m - reference_altitude_m
        self.n_slack = int(self.pitch_max is not None) + int(self.kappa_min is not None)
        m = N * (2 * int(self.pitch_max is not None) + int(self.kappa_min is not None))
        self.qp = DenseQP(N + self.n_slack, m, spec.solver.max_iter, spec.solver.eps_abs, spec.solver.eps_rel)
        qp = self.qp
        qp.x_l[N:] = 0.0
        for j in range(self.n_slack):
            qp.H[N + j, N + j] = sb.slack_weight
            qp.c[N + j] = sb.slack_weight
        self._HGG = np.zeros((N, N))
        self._tmpN = np.zeros(N)
        self._diag = np.arange(N)
        self._zeros = np.zeros(N)
        self.info = StepInfo()

        if not self.ltv:
            # eq. (25): Euler model linearised once at the origin (the trim point)
            A0, B0 = dyn.euler_jacobians(x_trim, 0.0, dt)
            self.A[:] = A0
            self.B[:] = B0
            self._build_gamma()
            self._build_hessian_state_part()

    # -- building blocks ----------------------------------------------------------------
    def _build_gamma(self):
        G, A, B = self.Gam, self.A, self.B
        G.fill(0.0)
        G[0, :, 0] = B[0]
        for i in range(1, self.N):
            np.matmul(A[i], G[i - 1], out=G[i])
            G[i, :, i] = B[i]

    def _build_hessian_state_part(self):
        """``Gamma' Q Gamma`` for diagonal Q with weights on theta (R_c) and kappa (1)."""
        Gt = self.Gam[:, ITH, :]
        Gk = self.Gam[:, IK, :]
        np.matmul(Gk.T, Gk, out=self._HGG)
        if self.Rc:
            self._HGG += self.Rc * (Gt.T @ Gt)

    def _rollout_lti(self, x0):
        xn, A = self.xnom, self.A[0]
        xn[0] = x0
        dx = self._dx
        np.subtract(x0, self.x_trim, out=dx)
        for i in range(self.N):
            dx = A @ dx
            np.add(self.x_trim, dx, out=xn[i + 1])

    def _rollout_ltv(self, x0):
        """Steps 2-3 of algorithm 4.1: roll the Euler model out along ``beta*`` and linearise."""
        xn, d, h = self.xnom, self.dyn, self.dt
        xn[0] = x0
        for i in range(self.N):
            b = self.bnom[i]
            d.euler_jacobians(xn[i], b, h, self.A[i], self.B[i])
            d.euler_step(xn[i], b, h, xn[i + 1])

    # -- one step -----------------------------------------------------------------------
    def step(self, x_hat: np.ndarray) -> StepInfo:
        """Algorithm 4.1, steps 2-6, from the estimate ``x_hat``; returns the step info."""
        N, qp, info = self.N, self.qp, self.info
        bnom = self.bnom  # the shifted tail: linearisation point (LTV) and fallback plan
        bnom[:-1] = self.plan[1:]
        bnom[-1] = 0.0
        # the QP's variables are deviations from ``base``: the tail (LTV) or zero (LTI)
        base = bnom if self.ltv else self._zeros
        if self.ltv:
            self._rollout_ltv(x_hat)
            self._build_gamma()
            self._build_hessian_state_part()
        else:
            self._rollout_lti(x_hat)
        if not np.all(np.isfinite(self.xnom)):
            return self._fallback(-8)
        Pc = input_weight(self.weights, float(x_hat[IK]))
        info.weight = Pc

        # Hessian and gradient
        H = qp.H
        H[:N, :N] = self._HGG
        H[self._diag, self._diag] += Pc
        xn = self.xnom[1:]
        Gt = self.Gam[:, ITH, :]
        Gk = self.Gam[:, IK, :]
        c = qp.c
        np.matmul(xn[:, IK], Gk, out=self._tmpN)
        c[:N] = self._tmpN
        if self.Rc:
            np.matmul(xn[:, ITH], Gt, out=self._tmpN)
            self._tmpN *= self.Rc
            c[:N] += self._tmpN
        if self.ltv:
            c[:N] += Pc * bnom
        # input bounds (on z: beta - base)
        np.subtract(-self.beta_max, base, out=qp.x_l[:N])
        np.subtract(self.beta_max, base, out=qp.x_u[:N])
        # softened state bounds
        if self.n_slack:
            self._fill_state_bounds(xn, Gt, Gk)

        update_H = self.ltv or not self.constant_weight or not qp._ready
        status = qp.solve(update_H=update_H, update_G=self.ltv)
        info.status = status
        info.iterations = qp.iterations
        info.solve_time_s = qp.solve_time_s
        if status != SOLVED:
            return self._fallback(status, keep_solver_info=True)
        z = qp.z
        np.add(base, z[:N], out=self.plan)
        np.clip(self.plan, -self.beta_max, self.beta_max, out=self.plan)
        j = N
        info.slack_pitch = info.slack_altitude = 0.0
        if self.pitch_max is not None:
            info.slack_pitch = max(0.0, float(z[j]))
            j += 1
        if self.kappa_min is not None:
            info.slack_altitude = max(0.0, float(z[j]))
        info.beta = float(self.plan[0])
        return info

    def _fill_state_bounds(self, xn, Gt, Gk):
        qp, N = self.qp, self.N
        G, hl, hu = qp.G, qp.h_l, qp.h_u
        r, j = 0, N
        if self.pitch_max is not None:
            G[r : r + N, :N] = Gt
            G[r : r + N, j] = -1.0
            np.subtract(self.pitch_max, xn[:, ITH], out=hu[r : r + N])
            r += N
            G[r : r + N, :N] = Gt
            G[r : r + N, j] = 1.0
            np.subtract(-self.pitch_max, xn[:, ITH], out=hl[r : r + N])
            r += N
            j += 1
        if self.kappa_min is not None:
            G[r : r + N, :N] = Gk
            G[r : r + N, j] = 1.0
            np.subtract(self.kappa_min, xn[:, IK], out=hl[r : r + N])

    def _fallback(self, status: int, keep_solver_info: bool = False) -> StepInfo:
        """A failed step: apply the shifted tail of the last good plan, clipped to the bounds."""
        info = self.info
        info.status = status
        if not keep_solver_info:
            info.iterations = 0
            info.solve_time_s = 0.0
            info.weight = math.nan
        np.clip(self.bnom, -self.beta_max, self.beta_max, out=self.plan)
        info.beta = float(self.plan[0])
        info.slack_pitch = info.slack_altitude = math.nan
        return info
