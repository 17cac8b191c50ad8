"""Condensed linear MPC on the paper's cost (eq. 28), LTI (eq. 25) or LTV (eqs. 26-27).

Decision variables ``z = (z_0 .. z_{N-1}, s)``: the rudder moves (LTI: ``beta_i``;
LTV: deviations ``beta_i - beta*_i`` from the linearisation point) and one slack
per softened state-bound kind. The QP is :mod:`auvsim.mpc.condensed`'s; the cost
is :class:`auvsim.mpc.cost.Cost`'s. All arrays are allocated once; PIQP's dense
solver is set up once and updated.
"""

from __future__ import annotations

from time import perf_counter as _now

import numpy as np

from ..vehicle.state import IK, ITH, NX
from . import condensed as _c
from .base import ControllerContext, Status, StepInfo, fallback
from .cost import Cost
from .solver import qp_backend


class MPC:
    """LTI (``spec.model == "lti"``) or LTV MPC of algorithm 4.1 (a :class:`~auvsim.mpc.base.Controller`)."""

    def __init__(self, spec, ctx: ControllerContext):
        dyn, dt = ctx.dyn, ctx.dt_s
        self.dyn, self.spec, self.dt = dyn, spec, dt
        self.ltv = spec.model == "ltv"
        N = self.N = spec.horizon_steps
        self.beta_max = spec.beta_max_rad
        self.x_trim = ctx.x_trim.copy()
        self.cost = Cost.from_spec(spec.weights, spec.state_bounds)
        self._qidx, self._qw = self.cost.state_index, self.cost.state_weight

        self.xnom = np.zeros((N + 1, NX))
        self.bnom = np.zeros(N)  # linearisation point (LTV)
        self.tail = np.zeros(N)  # shifted tail of the last plan: LTV's default point, the fallback
        self.plan = np.zeros(N)  # last applied plan, absolute beta
        self.u_prev = 0.0  # the input applied at the last step
        self.sqp_iterations = spec.sqp_iterations if self.ltv else 1
        self.free_response = self.ltv and spec.ltv.linearise_about == "free_response"
        self.trust = spec.ltv.trust_region_rad if self.ltv else None
        self.wd = self.cost.dbeta
        self.rate = None if spec.beta_rate_max_radps is None else spec.beta_rate_max_radps * dt
        self.A = np.zeros((N, NX, NX))
        self.B = np.zeros((N, NX))
        self.Gam = np.zeros((N, NX, N))
        self._dx = np.zeros(NX)
        self._dx2 = np.zeros(NX)
        self._jr = np.zeros((3, 4))
        self._write_H = True
        self.phase_s = np.zeros(3)
        gamma, kind = _c.sensitivity_kernel(lambda x: dyn.euler_jacobians(x, 0.0, dt)[0].copy(), _probe_states(ctx))
        self._sparse = kind == "sparse"

        sb = spec.state_bounds
        self.pitch_max = sb.pitch_max_rad
        self.kappa_min = None if sb.altitude_min_m is None else sb.altitude_min_m - ctx.reference_altitude_m
        self.n_slack = int(self.pitch_max is not None) + int(self.kappa_min is not None)
        m_state = N * (2 * int(self.pitch_max is not None) + int(self.kappa_min is not None))
        m = m_state + (N if self.rate is not None else 0)
        self.qp = qp_backend(spec.qp_solver)(N + self.n_slack, m, spec.solver.max_iter, spec.solver.eps_abs,
                                             spec.solver.eps_rel)
        qp = self.qp
        D = np.eye(N) - np.eye(N, k=-1)  # (D beta)_i = beta_i - beta_{i-1}; row 0 against u_prev
        self._wdDtD = self.wd * (D.T @ D)
        self._rate_row = m_state
        if self.rate is not None:
            qp.G[m_state:, :N] = D
        qp.x_l[N:] = 0.0
        for j in range(self.n_slack):
            qp.H[N + j, N + j], qp.c[N + j] = self.cost.slack_qp_terms()
        self._HGG = np.zeros((N, N))
        self._tmpN = np.zeros(N)
        self._zeros = np.zeros(N)
        self.info = StepInfo()

        if not self.ltv:
            # eq. (25): Euler model linearised once at the origin (the trim point)
            A0, B0 = dyn.euler_jacobians(ctx.x_trim, 0.0, dt)
            self.A[:] = A0
            self.B[:] = B0
            gamma(self.A, self.B, self.Gam)
            self._HGG[:] = self.cost.gamma_q_gamma(self.Gam)

    # -- the phases of one step (separate for the benchmarks) -----------------------------
    def linearise(self, x_hat: np.ndarray) -> bool:
        """The internal model's response along the linearisation point ``bnom`` (LTV: rollout
        and Jacobians, steps 2-3 of algorithm 4.1; LTI: free response of eq. 25).
        Returns False if the prediction is not finite."""
        if self.ltv:
            return _c.linearise_ltv(self.dyn.P, x_hat, self.bnom, self.dt, self.xnom, self.A, self.B, self._jr)
        return _c.linearise_lti(self.A[0], self.x_trim, x_hat, self.xnom, self._dx, self._dx2)

    def build_qp(self, x_hat: np.ndarray) -> float:
        """Fill the QP's arrays for this step; return the input weight P_c."""
        qp, N = self.qp, self.N
        Pc = self.cost.input_weight(float(x_hat[IK]))
        write_H = self.ltv or self.cost.mode != "constant" or not qp.ready
        _c.build_qp(self.A, self.B, self.Gam, self._HGG, self.xnom, self.bnom, self.ltv, self._sparse, self._qidx,
                    self._qw, float(Pc), float(self.beta_max), qp.H, qp.c, qp.x_l, qp.x_u, write_H)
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

    def warm_up(self, x_hat: np.ndarray) -> None:
        """Compile this controller's kernels (numba) on copies of its arrays: no state of the
        run and nothing of the PIQP solver changes."""
        def cp(a):
            return a.copy(order="K")  # same memory layout, so the same compiled signature

        qp = self.qp
        _c.shift_tail(cp(self.plan), cp(self.tail))
        if self.ltv:
            _c.linearise_ltv(self.dyn.P, x_hat, cp(self.bnom), self.dt, cp(self.xnom), cp(self.A), cp(self.B),
                             cp(self._jr))
        else:
            _c.linearise_lti(self.A[0], self.x_trim, x_hat, cp(self.xnom), cp(self._dx), cp(self._dx2))
        _c.build_qp(cp(self.A), cp(self.B), cp(self.Gam), cp(self._HGG), cp(self.xnom), cp(self.bnom), self.ltv,
                    self._sparse, self._qidx, self._qw, 1.0, float(self.beta_max), cp(qp.H), cp(qp.c), cp(qp.x_l),
                    cp(qp.x_u), True)
        _c.apply_plan(cp(self.bnom), cp(qp.solution), cp(self.plan), float(self.beta_max))

    # -- one step -----------------------------------------------------------------------
    def step(self, x_hat: np.ndarray) -> StepInfo:
        """Algorithm 4.1, steps 2-6, from the estimate ``x_hat``; returns the step info.
        ``self.phase_s`` gets the wall time of linearise, build_qp and solve (incl. PIQP),
        summed over the SQP iterations."""
        ph, info = self.phase_s, self.info
        _c.shift_tail(self.plan, self.tail)
        if self.ltv:
            if self.free_response:
                self.bnom.fill(0.0)
            else:
                self.bnom[:] = self.tail
        ph.fill(0.0)
        iters, solve_s, good = 0, 0.0, False
        for it in range(self.sqp_iterations):
            t0 = _now()
            finite = self.linearise(x_hat)
            t1 = _now()
            ph[0] += t1 - t0
            if not finite:
                if good:
                    break
                return fallback(self, Status.NUMERICS)
            info.weight = self.build_qp(x_hat)
            t2 = _now()
            ph[1] += t2 - t1
            status = self.solve()
            ph[2] += _now() - t2
            iters += info.iterations
            solve_s += info.solve_time_s
            if status != Status.SOLVED:
                if good:  # keep the last good SQP iterate
                    info.status = Status.SOLVED
                    break
                info.iterations, info.solve_time_s = iters, solve_s
                return fallback(self, status, keep_solver_info=True)
            good = True
            if it + 1 < self.sqp_iterations:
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
        if status != Status.SOLVED:
            return status
        sol = qp.solution
        info.beta = _c.apply_plan(self.bnom if self.ltv else self._zeros, sol, self.plan, float(self.beta_max))
        info.slack_pitch = info.slack_altitude = 0.0
        j = N
        if self.pitch_max is not None:
            info.slack_pitch = max(0.0, float(sol[j]))
            j += 1
        if self.kappa_min is not None:
            info.slack_altitude = max(0.0, float(sol[j]))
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


def _probe_states(ctx: ControllerContext) -> list[np.ndarray]:
    """States at which the internal model's Jacobian structure is checked: the trim and a
    fixed spread of manoeuvring states around it."""
    rng = np.random.default_rng(0)
    out = [ctx.x_trim.copy()]
    for _ in range(4):
        x = ctx.x_trim + rng.uniform(-1, 1, NX) * np.array([0.5, 0.3, 0.5, 0.8, 20.0, 1e-3])
        out.append(x)
    return out
