"""Condensed linear MPC on the paper's cost (eq. 28), LTI (eq. 25) or LTV (eqs. 26-27).

Decision variables ``z = (z_0 .. z_{N-1}, s)``: the rudder moves (LTI: ``beta_i``;
LTV: deviations ``beta_i - beta*_i`` from the linearisation point) and one slack
per softened state-bound kind. The QP is :mod:`auvsim.mpc.condensed`'s; the cost
is :class:`auvsim.mpc.cost.Cost`'s. All arrays are allocated once; PIQP's dense
solver is set up once and updated.
"""

from __future__ import annotations

from dataclasses import dataclass
from time import perf_counter as _now

import numpy as np

from ..core.jit import Arena
from . import condensed as _c
from .base import ControllerContext, Status, StepInfo, fallback
from .cost import Cost


@dataclass(frozen=True)
class CompiledMPC:
    """A linear MPC's declared compiled form (:class:`auvsim.loop.control_step.FusedStep`): the
    controller, and ``args = (vm, mb, ms, qb, qs, qidx)``, what its ``mpc_*`` kernels of
    :mod:`auvsim.mpc.condensed` take (the vehicle model ``(P, fns)``, its arena and slots, its QP's)."""

    ctrl: object
    args: tuple

    @property
    def vm(self):
        return self.args[0]


class MPC:
    """LTI (``spec.model == "lti"``) or LTV MPC of algorithm 4.1 (a :class:`~auvsim.mpc.base.Controller`)."""

    def __init__(self, spec, ctx: ControllerContext):
        dyn, dt = ctx.dyn, ctx.dt_s
        self.dyn, self.spec, self.dt = dyn, spec, dt
        self.ltv = spec.model == "ltv"
        N = self.N = spec.horizon_steps
        NX = self.nx = dyn.nx
        self._vm = dyn.vm  # the vehicle model as the kernels take it: its parameters and generated kernels
        self.beta_max = spec.beta_max_rad
        self.cost = Cost.from_spec(spec.weights, spec.state_bounds)
        self._qidx, self._qw = self.cost.state_index, self.cost.state_weight

        # every array of the controller is a view of one buffer (one argument of the fused step)
        self.arena = Arena(
            {
                "plan": (N,),
                "tail": (N,),
                "bnom": (N,),
                "xnom": (N + 1, NX),
                "A": (N, NX, NX),
                "B": (N, NX),
                "Gam": (N, NX, N),
                "HGG": (N, N),
                "dx": (NX,),
                "dx2": (NX,),
                "x_trim": (NX,),
                "wdDtD": (N, N),
                "zeros": (N,),
                "qw": (self._qw.size,),
                "prm": (len(_c.PRM),),
            }
        )
        ar = self.arena
        self.slots = ar.slots(_c.MPC_SLOTS)
        self.xnom = ar["xnom"]
        self.bnom = ar["bnom"]  # linearisation point (LTV)
        self.tail = ar["tail"]  # shifted tail of the last plan: LTV's default point, the fallback
        self.plan = ar["plan"]  # last applied plan, absolute beta
        self.x_trim = ar["x_trim"]
        self.x_trim[:] = ctx.x_trim
        ar["qw"][:] = self._qw
        self.u_prev = 0.0  # the input applied at the last step
        self.sqp_iterations = spec.sqp_iterations if self.ltv else 1
        self.free_response = self.ltv and spec.ltv.linearise_about == "free_response"
        self.trust = spec.ltv.trust_region_rad if self.ltv else None
        self.wd = self.cost.dbeta
        self.rate = None if spec.beta_rate_max_radps is None else spec.beta_rate_max_radps * dt
        self.A, self.B, self.Gam = ar["A"], ar["B"], ar["Gam"]
        self._write_H = True
        self.phase_s = np.zeros(3)

        sb = spec.state_bounds
        self.pitch_max = sb.pitch_max_rad
        self.kappa_min = None if sb.altitude_min_m is None else sb.altitude_min_m - ctx.reference_altitude_m
        self.n_slack = int(self.pitch_max is not None) + int(self.kappa_min is not None)
        m_state = N * (2 * int(self.pitch_max is not None) + int(self.kappa_min is not None))
        m = m_state + (N if self.rate is not None else 0)
        self.qp = _make_qp(spec, N + self.n_slack, m)
        qp = self.qp
        D = np.eye(N) - np.eye(N, k=-1)  # (D beta)_i = beta_i - beta_{i-1}; row 0 against u_prev
        self.arena["wdDtD"][:] = self.wd * (D.T @ D)
        if self.rate is not None:
            qp.G[m_state:, :N] = D
        qp.x_l[N:] = 0.0
        for j in range(self.n_slack):
            qp.H[N + j, N + j], qp.c[N + j] = self.cost.slack_qp_terms()
        self.qslots = qp.arena.slots(_c.QP_SLOTS)
        self._HGG = self.arena["HGG"]
        self._zeros = self.arena["zeros"]
        self.info = StepInfo()
        self._finish = np.zeros(3)  # beta, slack_pitch, slack_altitude of mpc_finish
        nan = float("nan")
        j_pitch = N if self.pitch_max is not None else -1
        j_kappa = N + int(self.pitch_max is not None) if self.kappa_min is not None else -1
        cost = self.cost
        prm = dict(
            ltv=self.ltv,
            free_response=self.free_response,
            state_dependent=cost.mode == "state_dependent",
            Pc=cost.Pc,
            a=cost.a,
            b=cost.b,
            beta_max=self.beta_max,
            wd=self.wd,
            trust=nan if self.trust is None else self.trust,
            pitch_max=nan if self.pitch_max is None else self.pitch_max,
            kappa_min=nan if self.kappa_min is None else self.kappa_min,
            rate=nan if self.rate is None else self.rate,
            rate_row=m_state,
            dt=dt,
            j_pitch=j_pitch,
            j_kappa=j_kappa,
        )
        self.arena["prm"][:] = [float(prm[k]) for k in _c.PRM]
        self._always_H = self.ltv or cost.mode != "constant"  # else H is written once
        self.qp_updates = {"update_G": self.ltv, "update_bounds": self.ltv or self.trust is not None}

        if not self.ltv:
            # eq. (25): Euler model linearised once at the origin (the trim point)
            A0, B0 = dyn.euler_jacobians(ctx.x_trim, 0.0, dt)
            self.A[:] = A0
            self.B[:] = B0
            _c.build_gamma(self._vm, self.A, self.B, self.Gam)
            self._HGG[:] = self.cost.gamma_q_gamma(self.Gam)

    def compiled(self) -> CompiledMPC | None:
        """This controller's compiled form: its kernels on its arenas. None with SQP iterations
        (their loop is :meth:`step`'s); a subclass that changes :meth:`step` declares None."""
        if self.sqp_iterations != 1:
            return None
        return CompiledMPC(self, (self._vm, self.arena.buf, self.slots, self.qp.arena.buf, self.qslots, self._qidx))

    # -- the phases of one step (separate for the benchmarks) -----------------------------
    def linearise(self, x_hat: np.ndarray) -> bool:
        """The internal model's response along the linearisation point ``bnom`` (LTV: rollout
        and Jacobians, steps 2-3 of algorithm 4.1; LTI: free response of eq. 25).
        Returns False if the prediction is not finite."""
        return _c.mpc_linearise(self._vm, x_hat, self.arena.buf, self.slots)

    def build_qp(self, x_hat: np.ndarray) -> float:
        """Fill the QP's arrays for this step (:func:`auvsim.mpc.condensed.mpc_build`); return
        the input weight P_c."""
        write_H = self._write_H = self._always_H or not self.qp.ready
        return _c.mpc_build(
            self._vm,
            x_hat,
            self.arena.buf,
            self.slots,
            self.qp.arena.buf,
            self.qslots,
            self._qidx,
            float(self.u_prev),
            write_H,
        )

    def warm_up(self, x_hat: np.ndarray) -> None:
        """Compile this controller's kernels (numba) on copies of its arenas: no state of the
        run and nothing of the QP solver changes."""
        mb, qb = self.arena.buf.copy(), self.qp.arena.buf.copy()
        _c.mpc_prepare(mb, self.slots)
        _c.mpc_linearise(self._vm, x_hat, mb, self.slots)
        _c.mpc_build(self._vm, x_hat, mb, self.slots, qb, self.qslots, self._qidx, 0.0, True)
        _c.mpc_finish(mb, self.slots, qb, self.qslots, self._finish.copy())

    # -- one step -----------------------------------------------------------------------
    def step(self, x_hat: np.ndarray) -> StepInfo:
        """Algorithm 4.1, steps 2-6, from the estimate ``x_hat``; returns the step info.
        ``self.phase_s`` gets the wall time of linearise, build_qp and solve (incl. PIQP),
        summed over the SQP iterations."""
        ph, info = self.phase_s, self.info
        _c.mpc_prepare(self.arena.buf, self.slots)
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

    def prediction(self) -> tuple[np.ndarray, np.ndarray]:
        """The last solved step's plan: the planned inputs (N,) and the states the internal model
        predicts for them, ``x_{i+1} = xnom_{i+1} + Gamma_i z`` (N, nx), from the QP's solution
        (``z``: the moves about the linearisation point, LTV; the inputs, LTI)."""
        z = self.qp.solution[: self.N]
        return self.plan.copy(), self.xnom[1:] + np.einsum("irj,j->ir", self.Gam, z)

    def solve_qp(self) -> int:
        """The QP solver on the QP built by :meth:`build_qp`; returns its status."""
        return self.qp.solve(update_H=self._write_H, **self.qp_updates)

    def solve(self) -> int:
        """Solve the QP built by :meth:`build_qp`; on success store the plan. Returns the status."""
        qp, info = self.qp, self.info
        status = self.solve_qp()
        info.status = status
        info.iterations = qp.iterations
        info.solve_time_s = qp.solve_time_s
        if status != Status.SOLVED:
            return status
        out = self._finish
        _c.mpc_finish(self.arena.buf, self.slots, qp.arena.buf, self.qslots, out)
        info.beta, info.slack_pitch, info.slack_altitude = float(out[0]), float(out[1]), float(out[2])
        return status


def _make_qp(spec, nz: int, m: int):
    """The QP of ``controller.qp_solver``: a backend plug-in's built at load behind its guard
    (:func:`auvsim.core.guest.guard_qp`); its failure to load or build, or an object that is not
    on :class:`auvsim.mpc.qp.QPArrays`, is exit 2 naming it."""
    from ..core import guest
    from .backends import QP_BACKENDS
    from .qp import QPArrays

    name = spec.qp_solver
    load = QP_BACKENDS[name].load
    if not guest.is_guest(load):
        cls = load()
        if guest.is_guest(cls):  # a plug-in's class behind an auvsim-made loader (backends._lazy)
            return _guest_qp(spec, cls, name, nz, m, QPArrays)
        return cls(nz, m, spec.solver.max_iter, spec.solver.eps_abs, spec.solver.eps_rel)
    cls = guest.at_load("QP backend", name, guest.module_of(load), "load()", load, key="controller.qp_solver")
    return _guest_qp(spec, cls, name, nz, m, QPArrays)


def _guest_qp(spec, cls, name, nz, m, QPArrays):
    from ..core import guest

    module = guest.module_of(cls)
    qp = guest.at_load(
        "QP backend",
        name,
        module,
        "cls(nz, m, max_iter, eps_abs, eps_rel)",
        cls,
        nz,
        m,
        spec.solver.max_iter,
        spec.solver.eps_abs,
        spec.solver.eps_rel,
        key="controller.qp_solver",
    )
    if not isinstance(qp, QPArrays):
        raise guest.contract(
            "QP backend",
            name,
            module,
            "cls(nz, m, max_iter, eps_abs, eps_rel)",
            f"built a {type(qp).__name__}; expected a subclass of auvsim.mpc.qp.QPArrays",
            key="controller.qp_solver",
        )
    guest.guard_qp(qp, name, module, Status)
    return qp
