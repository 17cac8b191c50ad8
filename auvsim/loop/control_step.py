"""One control step of the closed loop as two compiled calls around the QP solve, and the
step's row of the trajectory, which both ways of stepping write with the same kernel.

:func:`before_qp` runs, from the measurement to the QP, the estimator's cycle
(:func:`auvsim.estimation.ekf.ekf_cycle`) and the controller's preparation, linearisation
and QP build (:mod:`auvsim.mpc.condensed`'s ``mpc_*`` kernels); the QP solve stays a Python
call; :func:`after_qp` stores the plan and the slacks, then :func:`record_control` the step's
row. Every array reaches the kernels as a view of its owner's :class:`auvsim.core.jit.Arena`
(grouped per owner: the filter's, the controller's, the trajectory's), and :class:`FusedStep`
calls them through :func:`before_qp_at` and :func:`after_qp_at`, which take those arenas, their
slot tables and the models' parameters by address in one table
(:class:`auvsim.core.addressed.ArrayTable`, written once per run): one array argument and the
step's numbers, instead of fourteen arrays (numba's dispatch of a call fell from about 1.0 to
0.25 us, ``benchmarks/step_parts.py``).

The kernels are the ones the separate phases (``EKF.step_flags``, ``MPC.step``) call, in the
same order, so both ways give the same numbers bit for bit. :class:`FusedStep` is used by
:func:`auvsim.loop.simulate.simulate` when the controller declares this compiled form
(``compiled()`` returns an :class:`auvsim.mpc.linear.CompiledMPC`) and the filter, if any,
declares its own (``compiled()`` of :class:`auvsim.estimation.ekf.EKF`), and no fault is
injected (:mod:`auvsim.loop.faults`). A part that declares none is stepped by its methods.
"""

from __future__ import annotations

from time import perf_counter as _now

import numpy as np

from ..core import addressed as _at
from ..core.addressed import ArrayTable
from ..core.jit import kernel, slot_index, view1, view2
from ..estimation.ekf import REPAIR_THEN_DONE, REPAIR_THEN_UPDATE, ekf_cycle
from ..estimation.flags import FLAG_REPAIRED
from ..mpc import condensed as _c
from ..mpc.base import Status, fallback

NOT_FINITE = 32  # before_qp: the prediction is not finite, no QP was built
_REPAIR = REPAIR_THEN_UPDATE | REPAIR_THEN_DONE
_SOLVED = int(Status.SOLVED)
# the trajectory's records a control step writes (auvsim.loop.records), and the step's outcome
CONTROL_RECORDS = ("estimate", "covariance_diag", "beta_rad", "input_weight", "solve_time_s", "slack")
CR = slot_index("ControlRecord", CONTROL_RECORDS)
OUTCOME = ("beta", "slack_pitch", "slack_altitude", "weight", "status", "iterations", "solve_time_s")
OC = slot_index("Outcome", OUTCOME)


@kernel
def before_qp(stage, eP, eF, eb, es, beta, y, gate, x_hat, mP, mF, mb, ms, qb, qs, qidx, u_prev, write_H, out):
    """From the measurement ``y`` to the QP: ``stage`` 0 the filter's cycle (1: from its update,
    2: none; see :func:`~auvsim.estimation.ekf.ekf_cycle`) on its model ``(eP, eF)`` and arena
    ``eb``, ``es``, then the controller's ``mpc_prepare``, ``mpc_linearise`` and ``mpc_build`` from
    ``x_hat`` on its model ``(mP, mF)`` (:attr:`auvsim.vehicle.dynamics.Dynamics.vm`), its arena
    ``mb``, ``ms`` and its QP's ``qb``, ``qs`` (P_c into ``out[OC.weight]``). Arrays and numbers
    only, no tuple: numba's dispatch unboxes a tuple of arrays at about 0.5 us, an array at
    0.03 us. Returns the filter's bits (when it asks for a repair, nothing after it is done),
    plus :data:`NOT_FINITE` if the prediction is not finite (no QP built)."""
    r = 0
    if stage < 2:
        r = ekf_cycle(stage, (eP, eF), eb, es, beta, y, gate)
        if r & (REPAIR_THEN_UPDATE | REPAIR_THEN_DONE):
            return r
    vm = (mP, mF)
    _c.mpc_prepare(mb, ms)
    if not _c.mpc_linearise(vm, x_hat, mb, ms):
        return r | NOT_FINITE
    out[OC.weight] = _c.mpc_build(vm, x_hat, mb, ms, qb, qs, qidx, u_prev, write_H)
    return r


@kernel
def record_control(k, x_hat, cov, out, rec):
    """Row ``k`` of the control records: ``x_hat``, the diagonal of ``cov`` (0 if it has no rows:
    no filter) and the step's outcome ``out`` (:data:`OUTCOME`) into the trajectory ``rec =
    (tb, ts, status, iterations)`` (its float arena with the slots of :data:`CONTROL_RECORDS`,
    its status and iteration rows)."""
    tb, ts, st_row, it_row = rec
    est, covd, slack = view2(tb, ts, CR.estimate), view2(tb, ts, CR.covariance_diag), view2(tb, ts, CR.slack)
    for i in range(est.shape[1]):
        est[k, i] = x_hat[i]
        covd[k, i] = cov[i, i] if cov.shape[0] > 0 else 0.0
    view1(tb, ts, CR.beta_rad)[k] = out[OC.beta]
    view1(tb, ts, CR.input_weight)[k] = out[OC.weight]
    view1(tb, ts, CR.solve_time_s)[k] = out[OC.solve_time_s]
    slack[k, 0] = out[OC.slack_pitch]
    slack[k, 1] = out[OC.slack_altitude]
    st_row[k] = int(out[OC.status])
    it_row[k] = int(out[OC.iterations])


@kernel
def after_qp(solved, status, iterations, solve_s, mb, ms, qb, qs, k, x_hat, cov, out, tb, ts, st_row, it_row):
    """After the QP: if ``solved``, the plan and the slacks (``mpc_finish`` on the controller's
    arena ``mb``, ``ms`` and its QP's ``qb``, ``qs``, into ``out``); the solver's ``status``,
    ``iterations`` and ``solve_s`` into ``out``; then :func:`record_control` into the trajectory
    ``(tb, ts, st_row, it_row)`` (flat, as :func:`before_qp`'s)."""
    if solved:
        _c.mpc_finish(mb, ms, qb, qs, out)
    out[OC.status] = status
    out[OC.iterations] = iterations
    out[OC.solve_time_s] = solve_s
    record_control(k, x_hat, cov, out, (tb, ts, st_row, it_row))


# the rows of a FusedStep's ArrayTable (auvsim.core.addressed): the arrays both kernels take, fixed for a run
# (name: element type): the filter's model, its arena and slot table, the estimate, the controller's
# model, arena and slot table, its QP's, the weighted states, the outcome, the covariance, the trajectory's
# float arena and slot table, its status, iteration and filter-flag rows; the QP's solution
ROWS = {
    **{"eP": "f64", "eF": "i64", "eb": "f64", "es": "i64", "x_hat": "f64"},
    **{"mP": "f64", "mF": "i64", "mb": "f64", "ms": "i64", "qb": "f64", "qs": "i64", "qidx": "i64"},
    **{"out": "f64", "cov": "f64", "tb": "f64", "ts": "i64", "st": "i16", "it": "i32", "flags": "i8"},
    "x_qp": "f64",  # the QP backend's result_x: where a solved QP's solution is (read only)
}
RW = slot_index("StepRow", ROWS)


@kernel
def before_qp_at(T, stage, k, beta, y, gate, u_prev, write_H):
    """:func:`before_qp` on the arrays of the table ``T`` (:data:`ROWS`; the measurement ``y``, which
    may change from step to step, passed on its own): one array argument instead of fourteen. From
    ``stage`` 0 (the filter's whole cycle) the filter's flag bits go into row ``k`` of the
    trajectory's flags (a repair's bit is its caller's)."""
    r = before_qp(
        stage,
        _at.f64(T, RW.eP),
        _at.i64(T, RW.eF),
        _at.f64(T, RW.eb),
        _at.i64_2(T, RW.es),
        beta,
        y,
        gate,
        _at.f64(T, RW.x_hat),
        _at.f64(T, RW.mP),
        _at.i64(T, RW.mF),
        _at.f64(T, RW.mb),
        _at.i64_2(T, RW.ms),
        _at.f64(T, RW.qb),
        _at.i64_2(T, RW.qs),
        _at.i64(T, RW.qidx),
        u_prev,
        write_H,
        _at.f64(T, RW.out),
    )
    if stage == 0:
        _at.i8(T, RW.flags)[k] = r & 7
    return r


@kernel
def after_qp_at(T, solved, status, iterations, solve_s, k):
    """:func:`after_qp` on the arrays of the table ``T`` (:data:`ROWS`), a solved QP's solution first
    copied from the backend's ``result_x`` (:meth:`auvsim.mpc.qp.QPArrays.solve_leaving`) into the
    QP's arena; returns the input to apply."""
    if solved:
        x, sol = _at.f64(T, RW.x_qp), view1(_at.f64(T, RW.qb), _at.i64_2(T, RW.qs), _c.QS.solution)
        for i in range(sol.shape[0]):
            sol[i] = x[i]
    after_qp(
        solved,
        status,
        iterations,
        solve_s,
        _at.f64(T, RW.mb),
        _at.i64_2(T, RW.ms),
        _at.f64(T, RW.qb),
        _at.i64_2(T, RW.qs),
        k,
        _at.f64(T, RW.x_hat),
        _at.f64_2(T, RW.cov),
        _at.f64(T, RW.out),
        _at.f64(T, RW.tb),
        _at.i64_2(T, RW.ts),
        _at.i16(T, RW.st),
        _at.i32(T, RW.it),
    )
    return _at.f64(T, RW.out)[OC.beta]


def control_records(tr) -> tuple:
    """The trajectory ``tr`` as :func:`record_control` takes it."""
    return tr.arena.buf, tr.arena.slots(CONTROL_RECORDS), tr.status, tr.iterations


def record_info(k: int, x_hat, cov, info, out: np.ndarray, rec: tuple) -> None:
    """Row ``k`` of the control records from a controller's :class:`~auvsim.mpc.base.StepInfo`
    (the separate phases: the same kernel as the compiled step)."""
    out[OC.beta], out[OC.slack_pitch], out[OC.slack_altitude] = info.beta, info.slack_pitch, info.slack_altitude
    out[OC.weight], out[OC.status], out[OC.iterations] = info.weight, info.status, info.iterations
    out[OC.solve_time_s] = info.solve_time_s
    record_control(k, x_hat, cov, out, rec)


class FusedStep:
    """The control step of :func:`auvsim.loop.simulate.simulate` as :func:`before_qp`, the QP solve and
    :func:`after_qp` on the arrays of one run (``x_hat``: the filter's estimate, or the true
    state's view for a run without one), from the controller's and the filter's declared
    compiled forms. The step's record is the trajectory's row: the controller's ``info`` is
    written only by a fallback, ``u_prev``, ``plan`` and ``tail`` as by ``MPC.step``."""

    def __init__(self, form, ekf_form, ekf, x_hat: np.ndarray, rec: tuple, flags: np.ndarray, timed: bool = False):
        self.ctrl, self.ekf, self.x_hat, self.rec, self.flags = form.ctrl, ekf, x_hat, rec, flags
        self.timed = timed  # phase_s written each step (a run that records its phases)
        if ekf_form is not None:
            est, self.cov = (ekf_form.vm, ekf_form.buf, ekf_form.slots), ekf.cov
        else:
            est, self.cov = (form.vm, np.zeros(1), np.zeros((1, 4), dtype=np.int64)), np.zeros((0, 0))
        self.out = np.zeros(len(OUTCOME))
        self.phase_s = np.zeros(3)  # before_qp, the QP solver call, after_qp (when timed)
        (eP, eF), eb, es = est
        (mP, mF), mb, ms, qb, qs, qidx = form.args
        self._arrays = dict(eP=eP, eF=eF, eb=eb, es=es, x_hat=x_hat, mP=mP, mF=mF, mb=mb, ms=ms, qb=qb, qs=qs)
        self._arrays.update(qidx=qidx, out=self.out, cov=self.cov, tb=rec[0], ts=rec[1], st=rec[2], it=rec[3])
        self._arrays["flags"] = flags
        self._arrays["x_qp"] = form.ctrl.qp.result_x  # changes when the backend sets its solver up again
        self._table = ArrayTable.of(self._arrays, ROWS)  # the run's arrays by address: one argument
        self._T = self._table.table
        self._gate = ekf.gate if ekf is not None else 0.0
        c = self.ctrl
        self._updates = (c.qp_updates["update_G"], c.qp_updates["update_bounds"])

    def warm_up(self, y: np.ndarray) -> None:
        """Compile both kernels on copies of every array (nothing of the run changes)."""
        copies = ArrayTable.of({name: a.copy() for name, a in self._arrays.items()}, ROWS)  # keeps the copies
        T = copies.table
        stage = 0 if self.ekf is not None else 2
        before_qp_at(T, stage, 0, 0.0, y.copy(), 0.0, 0.0, True)
        after_qp_at(T, True, 1, 0, 0.0, 0)

    def step(self, k: int, beta: float, y: np.ndarray) -> float:
        """Control step ``k``: the filter's cycle with the last input ``beta`` and ``y`` (none at
        step 0), the QP, the plan; row ``k`` of the trajectory. Returns the input to apply."""
        timed = self.timed
        t0 = _now() if timed else 0.0
        c, ekf, qp, T = self.ctrl, self.ekf, self.ctrl.qp, self._T
        stage = 0 if (ekf is not None and k > 0) else 2
        write_H = c._write_H = c._always_H or not qp.ready
        beta = float(beta)
        r = before_qp_at(T, stage, k, beta, y, self._gate, c.u_prev, write_H)
        if r & _REPAIR:  # rare: the covariance is repaired in Python, the kernel resumes
            flags = 0
            while r & _REPAIR:
                ekf.repair()
                flags |= FLAG_REPAIRED
                again = 1 if r & REPAIR_THEN_UPDATE else 2
                r = before_qp_at(T, again, k, beta, y, self._gate, c.u_prev, write_H)
            r |= flags
            self.flags[k] = r & 7
        t1 = _now() if timed else 0.0
        if r & NOT_FINITE:
            status = self._fallback(Status.NUMERICS, False)
            iterations, solve_s = 0, 0.0
        else:
            status = qp.solve_leaving(write_H, *self._updates)
            iterations, solve_s = qp.iterations, qp.solve_time_s
            if qp.result_x is not self._arrays["x_qp"]:  # the backend's first set-up, or a new one
                self._arrays["x_qp"] = qp.result_x
                self._table = ArrayTable.of(self._arrays, ROWS)
                T = self._T = self._table.table
        t2 = _now() if timed else 0.0
        solved = status == _SOLVED
        if not solved and not r & NOT_FINITE:
            c.info.iterations, c.info.solve_time_s, c.info.weight = iterations, solve_s, self.out[OC.weight]
            self._fallback(status, True)
        beta = c.u_prev = after_qp_at(T, solved, int(status), iterations, solve_s, k)
        if timed:
            ph = self.phase_s
            ph[0], ph[1], ph[2] = t1 - t0, t2 - t1, _now() - t2
        return beta

    def _fallback(self, status: int, keep_solver_info: bool) -> int:
        """The controllers' common :func:`~auvsim.mpc.base.fallback`; its values into ``out``."""
        info = fallback(self.ctrl, status, keep_solver_info)
        f = self.out
        f[OC.beta], f[OC.slack_pitch], f[OC.slack_altitude], f[OC.weight] = (
            info.beta,
            info.slack_pitch,
            info.slack_altitude,
            info.weight,
        )
        return info.status
