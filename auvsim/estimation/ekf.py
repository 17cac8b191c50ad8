"""Extended Kalman Filter on the discrete model (step 1 of algorithm 4.1).

Generic over the model: ``step(x, beta, out)`` gives ``x_{k+1}`` and
``jac(x, beta, A, B)`` its Jacobian ``A``; measurements are linear, ``y = H x + v``
(all of auvsim's sensors are). On a linear model the filter is exactly the
linear Kalman filter. :meth:`EKF.for_vehicle` runs the time update on the
vehicle's Euler model (eqs. 20-21) as one compiled call, for every vehicle model (its generated
kernel, :mod:`auvsim.vehicle.codegen`, called by address).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.fnptr import call
from ..core.jit import Arena, kernel, slot_index, view1, view2, view3
from ..vehicle.codegen import K_EULER
from ..vehicle.state import IK
from . import algebra as _alg
from .algebra import APPLIED, GATED, NOT_FINITE, S_NOT_PD
from .flags import FLAG_GATED, FLAG_NOT_FINITE, FLAG_REPAIRED
from .rk4 import predict_rk4

FLAG_OF_OUTCOME = {GATED: FLAG_GATED, NOT_FINITE: FLAG_NOT_FINITE, S_NOT_PD: FLAG_REPAIRED}

# the filter's arrays, in the order of its slot table (``prm``: h, RK4 sub-steps or 0, h / sub-steps)
EKF_SLOTS = (
    "x",
    "cov",
    "H",
    "R",
    "Qn",
    "innovation",
    "nis",
    "xp",
    "A",
    "B",
    "tmp",
    "IKH",
    "PHt",
    "S",
    "gain",
    "ks",
    "Ks",
    "xs",
    "M",
    "S2",
    "prm",
)
ES = slot_index("EkfSlot", EKF_SLOTS)  # ES.cov: the position of "cov" in the table
# what ekf_cycle asks of the caller besides the flag bits: repair the covariance, then call
# again from the update (stage 1) or with the filter's step done (stage 2)
REPAIR_THEN_UPDATE, REPAIR_THEN_DONE = 8, 16


@kernel
def predict_vehicle(vm, x, beta, h, cov, Qn, A, B, xp, tmp):
    """EKF time update on the vehicle's Euler model in one pass: ``x <- F(x, beta)``,
    ``cov <- A cov A' + Qn`` with ``A`` the Jacobian at the old ``x`` (eqs. 20-21, 27);
    ``vm = (P, fns)``: the model (:attr:`auvsim.vehicle.dynamics.Dynamics.vm`)."""
    P, fns = vm
    call(fns[K_EULER], (P, x, beta, h, xp, A, B))
    for i in range(x.shape[0]):
        x[i] = xp[i]
    _alg.cov_predict(A, cov, Qn, tmp)


@kernel
def ekf_cycle(stage, vm, eb, es, beta, y, gate):
    """:meth:`EKF.step_flags` of a vehicle filter on its arena (``eb``, ``es``): from ``stage``
    0 predict with ``beta`` and check the covariance, then update with ``y``; returns the
    flag bits, plus :data:`REPAIR_THEN_UPDATE` (the check failed: nothing after it done) or
    :data:`REPAIR_THEN_DONE` (S not positive definite), where :meth:`EKF.repair` is the
    caller's. Stage 1: the update alone (after a repair by the check)."""
    x, cov = view1(eb, es, ES.x), view2(eb, es, ES.cov)
    tmp = view2(eb, es, ES.tmp)
    if stage == 0:
        prm = view1(eb, es, ES.prm)
        n = int(prm[1])
        if n > 0:
            predict_rk4(
                vm,
                x,
                beta,
                prm[2],
                n,
                cov,
                view2(eb, es, ES.Qn),
                view2(eb, es, ES.A),
                view1(eb, es, ES.xp),
                tmp,
                view2(eb, es, ES.ks),
                view3(eb, es, ES.Ks),
                view1(eb, es, ES.xs),
                view2(eb, es, ES.M),
                view2(eb, es, ES.S2),
            )
        else:
            predict_vehicle(
                vm,
                x,
                beta,
                prm[0],
                cov,
                view2(eb, es, ES.Qn),
                view2(eb, es, ES.A),
                view1(eb, es, ES.B),
                view1(eb, es, ES.xp),
                tmp,
            )
        if not _alg.is_spd(cov, tmp):
            return REPAIR_THEN_UPDATE
    out = _alg.kf_update(
        x,
        cov,
        view2(eb, es, ES.H),
        view2(eb, es, ES.R),
        y,
        view1(eb, es, ES.innovation),
        view2(eb, es, ES.PHt),
        view2(eb, es, ES.S),
        view2(eb, es, ES.gain),
        view2(eb, es, ES.IKH),
        tmp,
        gate,
        view1(eb, es, ES.nis),
    )
    if out == S_NOT_PD:
        return FLAG_REPAIRED | REPAIR_THEN_DONE
    if out == GATED:
        return FLAG_GATED
    if out == NOT_FINITE:
        return FLAG_NOT_FINITE
    return 0


@dataclass(frozen=True)
class CompiledEKF:
    """A vehicle filter's declared compiled form: what :func:`ekf_cycle` takes (the model ``vm =
    (P, fns)``, the filter's arena and its slot table :data:`EKF_SLOTS`)."""

    vm: tuple
    buf: np.ndarray
    slots: np.ndarray


class EKF:
    """The filter's state ``x`` (n,) and covariance ``cov`` (n, n), updated in place."""

    def __init__(self, step, jac, H: np.ndarray, R: np.ndarray, Qn: np.ndarray, x0: np.ndarray, cov0: np.ndarray):
        n = x0.size
        m = H.shape[0]
        self.step, self.jac = step, jac
        # every array of the filter is a view of one buffer (one argument of the fused step)
        self.arena = Arena(
            {
                "x": (n,),
                "cov": (n, n),
                "H": (m, n),
                "R": (m, m),
                "Qn": (n, n),
                "innovation": (m,),
                "nis": (1,),
                "xp": (n,),
                "A": (n, n),
                "B": (n,),
                "tmp": (n, n),
                "IKH": (n, n),
                "PHt": (n, m),
                "S": (m, m),
                "gain": (n, m),
                "err": (n,),
                "L": (n, n),
                "z": (n,),
                "ks": (4, n),
                "Ks": (4, n, n),
                "xs": (n,),
                "M": (n, n),
                "S2": (n, n),
                "prm": (3,),
            }
        )
        self.slots = self.arena.slots(EKF_SLOTS)
        a = self.arena
        self.H, self.R, self.Qn, self.x, self.cov = a["H"], a["R"], a["Qn"], a["x"], a["cov"]
        self.H[:], self.R[:], self.Qn[:], self.x[:], self.cov[:] = H, R, Qn, x0, cov0
        self.cov0 = self.cov.copy()
        self.innovation = a["innovation"]
        self.gate = 0.0  # normalised-innovation-squared threshold; <= 0: no gate
        self._xp, self._A, self._B, self._tmp, self._IKH = a["xp"], a["A"], a["B"], a["tmp"], a["IKH"]
        self._PHt, self._S, self._gain = a["PHt"], a["S"], a["gain"]
        self.nis = a["nis"]  # normalised innovation squared of the last update
        self.nis[0] = np.nan
        self._err, self._L, self._z = a["err"], a["L"], a["z"]
        self.set_consistency_states(())
        self._vehicle = None
        self._rk4 = None
        self.sampled_start = False  # start(): x_hat_0 drawn about the true state (a Monte Carlo set-up)
        self.start_index = None  # start(): the reading that gives kappa_hat_0 (the altimeter's)

    @classmethod
    def for_vehicle(cls, dyn, h: float, H, R, Qn, x0, cov0, rk4_substeps: int | None = None) -> EKF:
        """An EKF on the vehicle's model whose time update is one compiled call: the Euler model
        of eqs. (20)-(21), or with ``rk4_substeps`` the RK4 model of the plant's sub-steps
        (:mod:`auvsim.estimation.rk4`)."""
        ekf = cls(
            step=lambda x, b, out: dyn.euler_step(x, b, h, out),
            jac=lambda x, b, A, B: dyn.euler_jacobians(x, b, h, A, B),
            H=H,
            R=R,
            Qn=Qn,
            x0=x0,
            cov0=cov0,
        )
        a = ekf.arena
        ekf._vehicle = (dyn.vm, float(h))
        a["prm"][0] = float(h)
        if rk4_substeps is not None:
            ekf._rk4 = (int(rk4_substeps), a["ks"], a["Ks"], a["xs"], a["M"], a["S2"])
            a["prm"][1:] = int(rk4_substeps), float(h) / int(rk4_substeps)
        return ekf

    def start(self, x_true: np.ndarray, y: np.ndarray, rng) -> None:
        """The initial estimate, from the first reading ``y``: the trim state as built or, with
        :attr:`sampled_start`, ``x_true`` plus an error drawn from the initial covariance; then
        kappa from the altimeter (:attr:`start_index`)."""
        if self.sampled_start:  # x_hat_0 ~ N(x_0, P_0)
            self.x[:] = x_true + np.linalg.cholesky(self.cov) @ rng.standard_normal(x_true.shape[0])
        if self.start_index is not None:
            self.x[IK] = y[self.start_index]  # start from the first altitude measurement

    def compiled(self) -> CompiledEKF | None:
        """The filter's compiled form (:func:`ekf_cycle` on its arena) for a vehicle filter
        (:meth:`for_vehicle`); None for a filter on other step functions. A subclass that changes the filter's
        arithmetic (``predict``, ``check``, ``update``, ``step_flags``) declares None."""
        if self._vehicle is None:
            return None
        return CompiledEKF(self._vehicle[0], self.arena.buf, self.slots)

    def predict(self, beta: float):
        """Time update with the input applied over the last period."""
        if self._rk4 is not None:
            vm, h = self._vehicle
            n, ks, Ks, xs, M, S = self._rk4
            predict_rk4(
                vm, self.x, float(beta), h / n, n, self.cov, self.Qn, self._A, self._xp, self._tmp, ks, Ks, xs, M, S
            )
            return
        if self._vehicle is not None:
            vm, h = self._vehicle
            predict_vehicle(vm, self.x, float(beta), h, self.cov, self.Qn, self._A, self._B, self._xp, self._tmp)
            return
        self.jac(self.x, beta, self._A, self._B)
        self.step(self.x, beta, self._xp)
        self.x[:] = self._xp
        _alg.cov_predict(self._A, self.cov, self.Qn, self._tmp)

    def update(self, y: np.ndarray) -> int:
        """Measurement update (Joseph form, symmetric result); returns the outcome
        (``APPLIED``, ``GATED``, ``NOT_FINITE``, ``S_NOT_PD`` of :mod:`auvsim.estimation.algebra`).
        A rejected measurement leaves the estimate and the covariance as predicted."""
        outcome = _alg.kf_update(
            self.x,
            self.cov,
            self.H,
            self.R,
            np.asarray(y, dtype=float),
            self.innovation,
            self._PHt,
            self._S,
            self._gain,
            self._IKH,
            self._tmp,
            self.gate,
            self.nis,
        )
        if outcome == S_NOT_PD:  # innovation covariance not PD: the state covariance is broken
            self.repair()
        return outcome

    def check(self) -> bool:
        """Repair the covariance if it is not finite, symmetric and positive definite; True if repaired."""
        if _alg.is_spd(self.cov, self._tmp):
            return False
        self.repair()
        return True

    def repair(self) -> None:
        """Make the covariance symmetric positive definite again (eigenvalues floored), or
        reset it to the initial covariance if it is not finite."""
        cov = self.cov
        if not np.all(np.isfinite(cov)):
            cov[:] = self.cov0
            return
        S = 0.5 * (cov + cov.T)
        w, V = np.linalg.eigh(S)
        floor = 1e-12 * max(1.0, float(np.max(np.abs(w))))
        cov[:] = (V * np.maximum(w, floor)) @ V.T
        cov[:] = 0.5 * (cov + cov.T)

    def set_consistency_states(self, idx) -> None:
        """The states whose estimation error carries noise (:func:`auvsim.estimation.setup.noise_states`):
        :meth:`nees_block` is the NEES of their full covariance block."""
        m = len(idx)
        self.consistency_states = np.array(idx, dtype=np.int64)
        self._block = (self.consistency_states, np.zeros(m), np.zeros((m, m)), np.zeros((m, m)), np.zeros(m))

    def nees_arrays(self) -> tuple:
        """``(x, cov, L, z, err, idx, eb, cb, Lb, zb)``: the estimate, its covariance and the scratch
        arrays of :meth:`nees` and of :meth:`nees_block`, for compiled callers that compute them in
        place (:mod:`auvsim.loop.between_steps`)."""
        return (self.x, self.cov, self._L, self._z, self._err) + self._block

    def nees(self, x_true: np.ndarray) -> float:
        """Normalised estimation error squared of the current estimate against the true state."""
        np.subtract(self.x, x_true, out=self._err)
        return _alg.nees(self._err, self.cov, self._L, self._z)

    def nees_block(self, x_true: np.ndarray) -> float:
        """The NEES of the states that carry noise (:attr:`consistency_states`) with their full
        covariance block; NaN when none are set."""
        np.subtract(self.x, x_true, out=self._err)
        idx, eb, cb, Lb, zb = self._block
        return _alg.nees_block(self._err, self.cov, idx, eb, cb, Lb, zb)

    def step_flags(self, beta: float, y: np.ndarray, after_predict=None) -> int:
        """One step of algorithm 4.1's estimator: predict with ``beta``, check the covariance,
        update with ``y``; returns the step's flag bits (:data:`ESTIMATOR_FLAGS`).
        ``after_predict(cov)`` (a fault hook, :mod:`auvsim.loop.faults`) sees the predicted
        covariance; when it returns True the check is skipped."""
        self.predict(beta)
        skip = after_predict is not None and after_predict(self.cov)
        flags = FLAG_REPAIRED if not skip and self.check() else 0
        outcome = self.update(y)
        if outcome != APPLIED:
            flags |= FLAG_OF_OUTCOME[outcome]
        return flags

    def warm_up(self, y: np.ndarray) -> None:
        """Compile the filter's kernels with one cycle on ``y``; its state is restored after."""
        x, cov, nis = self.x.copy(), self.cov.copy(), self.nis.copy()
        self.step_flags(0.0, y)
        self.x[:], self.cov[:], self.nis[:] = x, cov, nis
