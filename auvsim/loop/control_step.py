"""One control step of the closed loop as two compiled calls around the QP solve.

:func:`before_qp` runs, from the measurement to the QP, the estimator's cycle
(:func:`auvsim.estimation.ekf.ekf_cycle`) and the controller's preparation, linearisation
and QP build (:mod:`auvsim.mpc.condensed`'s ``mpc_*`` kernels); the QP solve stays a Python
call; :func:`after_qp` stores the plan, the slacks and the step's row of the trajectory.
Every array reaches the kernels as a view of its owner's :class:`auvsim.core.jit.Arena`, so a
call has a few arguments, whatever the number of arrays.

The kernels are the ones the separate phases (``EKF.step_flags``, ``MPC.step``) call, in the
same order, so both ways give the same numbers bit for bit. :class:`FusedStep` is used by
:func:`auvsim.loop.simulate.simulate` when the controller is an :class:`auvsim.mpc.linear.MPC` with one
linearisation per step and the filter (if any) is a vehicle EKF, both with the stock methods:
a wrapper or subclass that replaces ``EKF.predict``, ``EKF.check``, ``EKF.update``,
``EKF.step_flags`` or ``MPC.step`` gets the separate phases, so that it is called.
"""

from __future__ import annotations

from time import perf_counter as _now

import numpy as np

from ..estimation.ekf import EKF, REPAIR_THEN_DONE, REPAIR_THEN_UPDATE, ekf_cycle
from ..estimation.flags import FLAG_REPAIRED
from ..core.jit import kernel, view1, view2
from ..mpc import condensed as _c
from ..mpc.base import Status, fallback
from ..mpc.linear import MPC
from ..vehicle.state import NX

NOT_FINITE = 32  # before_qp: the prediction is not finite, no QP was built
_REPAIR = REPAIR_THEN_UPDATE | REPAIR_THEN_DONE
_SOLVED = int(Status.SOLVED)
_STOCK = {"EKF": {n: getattr(EKF, n) for n in ("predict", "check", "update", "step_flags", "repair")},
          "MPC": {n: getattr(MPC, n) for n in ("step",)}}
# the rows of the trajectory's float arena that after_qp writes (auvsim.loop.simulate.Trajectory.allocate)
TRAJECTORY_SLOTS = ("estimate", "covariance_diag", "beta_rad", "input_weight", "solve_time_s", "slack")
_EST, _COVD, _BETA, _WEIGHT, _SOLVE, _SLACK = range(6)


@kernel
def before_qp(stage, P, eb, es, beta, y, gate, x_hat, mb, ms, qb, qs, qidx, u_prev, write_H, weight):
    """From the measurement ``y`` to the QP: ``stage`` 0 the filter's cycle (1: from its update,
    2: none; see :func:`~auvsim.estimation.ekf.ekf_cycle`), then the controller's
    ``mpc_prepare``, ``mpc_linearise`` and ``mpc_build`` from ``x_hat`` (P_c into ``weight[0]``).
    Returns the filter's bits (when it asks for a repair, nothing after it is done), plus
    :data:`NOT_FINITE` if the prediction is not finite (no QP built)."""
    r = 0
    if stage < 2:
        r = ekf_cycle(stage, P, eb, es, beta, y, gate)
        if r & (REPAIR_THEN_UPDATE | REPAIR_THEN_DONE):
            return r
    _c.mpc_prepare(mb, ms)
    if not _c.mpc_linearise(P, x_hat, mb, ms):
        return r | NOT_FINITE
    weight[0] = _c.mpc_build(x_hat, mb, ms, qb, qs, qidx, u_prev, write_H)
    return r


@kernel
def after_qp(solved, mb, ms, qb, qs, fin, k, x_hat, cov, tb, ts, status, iterations, solve_s, st_row, it_row):
    """After the QP: if ``solved``, the plan and the slacks (``mpc_finish`` into ``fin``);
    then row ``k`` of the trajectory (float arena ``tb``, ``ts``; ``status`` into ``st_row``,
    ``iterations`` into ``it_row``) from ``x_hat``, the diagonal of ``cov`` (0 if it has no
    rows: no filter), ``fin`` (beta, slacks) and ``fin[3]`` (P_c)."""
    if solved:
        _c.mpc_finish(mb, ms, qb, qs, fin)
    est, covd, slack = view2(tb, ts, _EST), view2(tb, ts, _COVD), view2(tb, ts, _SLACK)
    for i in range(NX):
        est[k, i] = x_hat[i]
        covd[k, i] = cov[i, i] if cov.shape[0] > 0 else 0.0
    view1(tb, ts, _BETA)[k] = fin[0]
    view1(tb, ts, _WEIGHT)[k] = fin[3]
    view1(tb, ts, _SOLVE)[k] = solve_s
    slack[k, 0] = fin[1]
    slack[k, 1] = fin[2]
    st_row[k] = status
    it_row[k] = iterations


def fusable(ctrl, ekf) -> bool:
    """True if :class:`FusedStep` runs this controller and filter (see the module docstring)."""
    if type(ctrl) is not MPC or ctrl.sqp_iterations != 1 or any(getattr(MPC, n) is not f for n, f in
                                                                _STOCK["MPC"].items()):
        return False
    if any(n in vars(ctrl) for n in _STOCK["MPC"]):  # a method replaced on this instance (a wrapper)
        return False
    if ekf is None:
        return True
    return (type(ekf) is EKF and ekf._vehicle is not None
            and all(getattr(EKF, n) is f for n, f in _STOCK["EKF"].items()))


class FusedStep:
    """The control step of :func:`auvsim.loop.simulate.simulate` as :func:`before_qp`, the QP solve and
    :func:`after_qp` on the arrays of one run (``x_hat``: the filter's estimate, or the true
    state's view for a run without one). The step's record is the trajectory's row: the
    controller's ``info`` is written only by a fallback, ``u_prev``, ``plan`` and ``tail`` as
    by ``MPC.step``."""

    def __init__(self, ctrl: MPC, ekf: EKF | None, x_hat: np.ndarray, tr):
        self.ctrl, self.ekf, self.x_hat, self.tr = ctrl, ekf, x_hat, tr
        self.P = ctrl.dyn.P
        if ekf is not None:
            self.eb, self.es, self.cov = ekf.arena.buf, ekf.slots, ekf.cov
        else:
            self.eb, self.es, self.cov = np.zeros(1), np.zeros((1, 4), dtype=np.int64), np.zeros((0, 0))
        self.ts = tr.arena.slots(TRAJECTORY_SLOTS)
        self.fin = np.zeros(4)  # beta, slack_pitch, slack_altitude, P_c
        self.weight = self.fin[3:]
        self.phase_s = np.zeros(3)  # before_qp, the QP solver call, after_qp
        qp = ctrl.qp
        # the arguments that are the same at every step
        self._mpc = (x_hat, ctrl.arena.buf, ctrl.slots, qp.arena.buf, ctrl.qslots, ctrl._qidx)
        self._rec = (ctrl.arena.buf, ctrl.slots, qp.arena.buf, ctrl.qslots, self.fin)
        self._rec2 = (x_hat, self.cov, tr.arena.buf, self.ts)
        self._rows = (tr.status, tr.iterations)
        self._updates = (ctrl.qp_updates["update_G"], ctrl.qp_updates["update_bounds"])

    def warm_up(self, y: np.ndarray) -> None:
        """Compile both kernels on copies of every array (nothing of the run changes)."""
        c = self.ctrl
        mb, qb, eb = c.arena.buf.copy(), c.qp.arena.buf.copy(), self.eb.copy()
        before_qp(0 if self.ekf is not None else 2, self.P, eb, self.es, 0.0, y.copy(), 0.0, self.x_hat.copy(), mb,
                  c.slots, qb, c.qslots, c._qidx, 0.0, True, self.fin.copy())
        after_qp(True, mb, c.slots, qb, c.qslots, self.fin.copy(), 0, self.x_hat.copy(), self.cov.copy(),
                 self.tr.arena.buf.copy(), self.ts, 0, 0, 0.0, self.tr.status.copy(), self.tr.iterations.copy())

    def step(self, k: int, beta: float, y: np.ndarray) -> float:
        """Control step ``k``: the filter's cycle with the last input ``beta`` and ``y`` (none at
        step 0), the QP, the plan; row ``k`` of the trajectory. Returns the input to apply."""
        t0 = _now()
        c, ekf, qp = self.ctrl, self.ekf, self.ctrl.qp
        stage = 0 if (ekf is not None and k > 0) else 2
        gate = ekf.gate if ekf is not None else 0.0
        write_H = c._write_H = c._always_H or not qp.ready
        beta = float(beta)
        r = before_qp(stage, self.P, self.eb, self.es, beta, y, gate, *self._mpc, c.u_prev, write_H, self.weight)
        if r & _REPAIR:  # rare: the covariance is repaired in Python, the kernel resumes
            flags = 0
            while r & _REPAIR:
                ekf.repair()
                flags |= FLAG_REPAIRED
                r = before_qp(1 if r & REPAIR_THEN_UPDATE else 2, self.P, self.eb, self.es, beta, y, gate, *self._mpc,
                              c.u_prev, write_H, self.weight)
            r |= flags
        if stage == 0:
            self.tr.est_flags[k] = r & 7
        t1 = _now()
        if r & NOT_FINITE:
            status = self._fallback(Status.NUMERICS, False)
            iterations, solve_s = 0, 0.0
        else:
            status = qp.solve(write_H, *self._updates)
            iterations, solve_s = qp.iterations, qp.solve_time_s
        t2 = _now()
        solved = status == _SOLVED
        if not solved and not r & NOT_FINITE:
            c.info.iterations, c.info.solve_time_s, c.info.weight = iterations, solve_s, self.fin[3]
            self._fallback(status, True)
        after_qp(solved, *self._rec, k, *self._rec2, int(status), iterations, solve_s, *self._rows)
        beta = c.u_prev = float(self.fin[0])
        ph = self.phase_s
        ph[0], ph[1], ph[2] = t1 - t0, t2 - t1, _now() - t2
        return beta

    def _fallback(self, status: int, keep_solver_info: bool) -> int:
        """The controllers' common :func:`~auvsim.mpc.base.fallback`; its values into ``fin``."""
        info = fallback(self.ctrl, status, keep_solver_info)
        f = self.fin
        f[0], f[1], f[2], f[3] = info.beta, info.slack_pitch, info.slack_altitude, info.weight
        return info.status
