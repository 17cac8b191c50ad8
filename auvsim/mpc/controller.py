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
from time import perf_counter as _now

import numpy as np

from .. import kernels as _k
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
        self.bnom = np.zeros(N)  # linearisation point (LTV)
        self.tail = np.zeros(N)  # shifted tail of the last plan: LTV's default point, the fallback
        self.plan = np.zeros(N)  # last applied plan, absolute beta
        self.u_prev = 0.0  # the input applied at the last step
        self.K = spec.sqp_iterations if self.ltv else 1
        self.free_response = self.ltv and spec.ltv.linearise_about == "free_response"
        self.trust = spec.ltv.trust_region_rad if self.ltv else None
        self.wd = float(w.dbeta)
        self.rate = None if spec.beta_rate_max_radps is None else spec.beta_rate_max_radps * dt
        self.A = np.zeros((N, NX, NX))
        self.B = np.zeros((N, NX))
        self.Gam = np.zeros((N, NX, N))
        self._dx = np.zeros(NX)
        self._dx2 = np.zeros(NX)
        self._jr = np.zeros((3, 4))
        self._write_H = True
        self.phase_s = np.zeros(3)

        sb = spec.state_bounds
        self.pitch_max = sb.pitch_max_rad
        self.kappa_min = None if sb.altitude_min_m is None else sb.altitude_min_m - reference_altitude_m
        self.n_slack = int(self.pitch_max is not None) + int(self.kappa_min is not None)
        m_state = N * (2 * int(self.pitch_max is not None) + int(self.kappa_min is not None))
        m = m_state + (N if self.rate is not None else 0)
        self.qp = DenseQP(N + self.n_slack, m, spec.solver.max_iter, spec.solver.eps_abs, spec.solver.eps_rel)
        qp = self.qp
        D = np.eye(N) - np.eye(N, k=-1)  # (D beta)_i = beta_i - beta_{i-1}; row 0 against u_prev
        self._wdDtD = self.wd * (D.T @ D)
        self._rate_row = m_state
        if self.rate is not None:
            qp.G[m_state:, :N] = D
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

    # -- the phases of one step (separate for the benchmarks) -----------------------------
    def _build_gamma(self):
        _k.build_gamma(self.A, self.B, self.Gam)

    def _build_hessian_state_part(self):
        """``Gamma' Q Gamma`` for diagonal Q with weights on theta (R_c) and kappa (1)."""
        Gk, Gt = self.Gam[:, IK, :], self.Gam[:, ITH, :]
        self._HGG[:] = Gk.T @ Gk + self.Rc * (Gt.T @ Gt)

    def linearise(self, x_hat: np.ndarray) -> bool:
        """The internal model's response along the linearisation point ``bnom`` (LTV: rollout
        and Jacobians, steps 2-3 of algorithm 4.1; LTI: free response of eq. 25).
        Returns False if the prediction is not finite."""
        if self.ltv:
            return _k.linearise_ltv(self.dyn.P, x_hat, self.bnom, self.dt, self.xnom, self.A, self.B, self._jr)
        return _k.linearise_lti(self.A[0], self.x_trim, x_hat, self.xnom, self._dx, self._dx2)

    def build_qp(self, x_hat: np.ndarray) -> float:
        """Fill the QP's arrays for this step; return the input weight P_c."""
        qp, N = self.qp, self.N
        Pc = input_weight(self.weights, float(x_hat[IK]))
        write_H = self.ltv or not self.constant_weight or not qp._ready
        _k.build_qp(self.A, self.B, self.Gam, self._HGG, self.xnom, self.bnom, self.ltv, float(self.Rc), float(Pc),
                    float(self.beta_max), qp.H, qp.c, qp.x_l, qp.x_u, write_H)
        base = self.bnom if self.ltv else self._zeros
        if self.wd:  # input-rate weight: wd |D beta - e_0 u_prev|^2 with beta = base + z
            if write_H:
                qp.H[:N, :N] += self._wdDtD
            np.dot(self._wdDtD, base, out=self._tmpN)
            qp.c[:N] += self._tmpN
            qp.c[0] -= self.wd * self.u_prev
        if self.trust is not None:
            np.maximum(qp.x_l[:N], -self.trust, out=qp.x_l[:N])
            np.minimum(qp.x_u[:N], self.trust, out=qp.x_u[:N])
        if self.n_slack:
            self._fill_state_bounds(self.xnom[1:], self.Gam[:, ITH, :], self.Gam[:, IK, :])
        if self.rate is not None:  # D z in [-r dt, r dt] - (D base - e_0 u_prev)
            r0 = self._rate_row
            hl, hu = qp.h_l[r0 : r0 + N], qp.h_u[r0 : r0 + N]
            hl[0] = base[0] - self.u_prev
            np.subtract(base[1:], base[:-1], out=hl[1:])
            np.subtract(self.rate, hl, out=hu)
            np.subtract(-self.rate, hl, out=hl)
        self._write_H = write_H
        return Pc

    # -- one step -----------------------------------------------------------------------
    def step(self, x_hat: np.ndarray) -> StepInfo:
        """Algorithm 4.1, steps 2-6, from the estimate ``x_hat``; returns the step info.
        ``self.phase_s`` gets the wall time of linearise, build_qp and solve (incl. PIQP),
        summed over the SQP iterations."""
        ph, info = self.phase_s, self.info
        _k.shift_tail(self.plan, self.tail)
        if self.ltv:
            if self.free_response:
                self.bnom.fill(0.0)
            else:
                self.bnom[:] = self.tail
        ph.fill(0.0)
        iters, solve_s, good = 0, 0.0, False
        for it in range(self.K):
            t0 = _now()
            finite = self.linearise(x_hat)
            t1 = _now()
            ph[0] += t1 - t0
            if not finite:
                if good:
                    break
                return self._fallback(-8)
            info.weight = self.build_qp(x_hat)
            t2 = _now()
            ph[1] += t2 - t1
            status = self.solve()
            ph[2] += _now() - t2
            iters += info.iterations
            solve_s += info.solve_time_s
            if status != SOLVED:
                if good:  # keep the last good SQP iterate
                    info.status = SOLVED
                    break
                info.iterations, info.solve_time_s = iters, solve_s
                return self._fallback(status, keep_solver_info=True)
            good = True
            if it + 1 < self.K:
                self.bnom[:] = self.plan  # re-linearise about the new solution
        info.iterations, info.solve_time_s = iters, solve_s
        self.u_prev = info.beta
        return info

    def solve(self) -> int:
        """Solve the QP built by :meth:`build_qp`; on success store the plan. Returns the status."""
        N, qp, info = self.N, self.qp, self.info
        status = qp.solve(update_H=self._write_H, update_G=self.ltv, update_bounds=self.ltv or self.trust is not None)
        info.status = status
        info.iterations = qp.iterations
        info.solve_time_s = qp.solve_time_s
        if status != SOLVED:
            return status
        z = qp.z
        info.beta = _k.apply_plan(self.bnom if self.ltv else self._zeros, z, self.plan, float(self.beta_max))
        info.slack_pitch = info.slack_altitude = 0.0
        j = N
        if self.pitch_max is not None:
            info.slack_pitch = max(0.0, float(z[j]))
            j += 1
        if self.kappa_min is not None:
            info.slack_altitude = max(0.0, float(z[j]))
        return status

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
        return fallback(self, status, keep_solver_info)


def fallback(ctrl, status: int, keep_solver_info: bool = False) -> StepInfo:
    """A failed step of any controller (``info``, ``tail``, ``plan``, ``beta_max``, ``rate``,
    ``u_prev``): apply the shifted tail of the last good plan, clipped to the bounds and to
    the rate bound from the last applied input; the status is recorded."""
    info = ctrl.info
    info.status = status
    if not keep_solver_info:
        info.iterations = 0
        info.solve_time_s = 0.0
        info.weight = math.nan
    np.clip(ctrl.tail, -ctrl.beta_max, ctrl.beta_max, out=ctrl.plan)
    if ctrl.rate is not None:
        ctrl.plan[0] = min(max(ctrl.plan[0], ctrl.u_prev - ctrl.rate), ctrl.u_prev + ctrl.rate)
    info.beta = float(ctrl.plan[0])
    info.slack_pitch = info.slack_altitude = math.nan
    ctrl.u_prev = info.beta
    return info
