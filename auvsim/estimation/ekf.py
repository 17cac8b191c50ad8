"""Extended Kalman Filter on the discrete model (step 1 of algorithm 4.1).

Generic over the model: ``step(x, beta, out)`` gives ``x_{k+1}`` and
``jac(x, beta, A, B)`` its Jacobian ``A``; measurements are linear, ``y = H x + v``
(all of auvsim's sensors are). On a linear model the filter is exactly the
linear Kalman filter. :meth:`EKF.for_vehicle` runs the time update on the
vehicle's Euler model (eqs. 20-21) as one compiled call.
"""

from __future__ import annotations

import numpy as np

from ..jit import kernel
from ..vehicle.equations import euler_step_jac
from ..vehicle.state import NX
from . import algebra as _alg
from .algebra import APPLIED, GATED, NOT_FINITE, S_NOT_PD
from .flags import FLAG_GATED, FLAG_NOT_FINITE, FLAG_REPAIRED
from .rk4 import predict_rk4

FLAG_OF_OUTCOME = {GATED: FLAG_GATED, NOT_FINITE: FLAG_NOT_FINITE, S_NOT_PD: FLAG_REPAIRED}

@kernel
def predict_vehicle(P, x, beta, h, cov, Qn, A, B, xp, tmp, jr):
    """EKF time update on the vehicle's Euler model in one pass: ``x <- F(x, beta)``,
    ``cov <- A cov A' + Qn`` with ``A`` the Jacobian at the old ``x`` (eqs. 20-21, 27)."""
    euler_step_jac(P, x, beta, h, xp, A, B, jr)
    for i in range(NX):
        x[i] = xp[i]
    _alg.cov_predict(A, cov, Qn, tmp)


class EKF:
    """The filter's state ``x`` (n,) and covariance ``cov`` (n, n), updated in place."""

    def __init__(self, step, jac, H: np.ndarray, R: np.ndarray, Qn: np.ndarray, x0: np.ndarray, cov0: np.ndarray):
        n = x0.size
        m = H.shape[0]
        self.step, self.jac = step, jac
        self.H = np.ascontiguousarray(H, dtype=float)
        self.R = np.ascontiguousarray(R, dtype=float)
        self.Qn = np.ascontiguousarray(Qn, dtype=float)
        self.x = x0.astype(float).copy()
        self.cov = cov0.astype(float).copy()
        self.cov0 = self.cov.copy()
        self.innovation = np.zeros(m)
        self.gate = 0.0  # normalised-innovation-squared threshold; <= 0: no gate
        self._xp = np.zeros(n)
        self._A = np.zeros((n, n))
        self._B = np.zeros(n)
        self._tmp = np.zeros((n, n))
        self._IKH = np.zeros((n, n))
        self._PHt = np.zeros((n, m))
        self._S = np.zeros((m, m))
        self._gain = np.zeros((n, m))
        self.nis = np.full(1, np.nan)  # normalised innovation squared of the last update
        self._err = np.zeros(n)
        self._L = np.zeros((n, n))
        self._z = np.zeros(n)
        self._vehicle = None
        self._rk4 = None

    @classmethod
    def for_vehicle(cls, dyn, h: float, H, R, Qn, x0, cov0, rk4_substeps: int | None = None) -> EKF:
        """An EKF on the vehicle's model whose time update is one compiled call: the Euler model
        of eqs. (20)-(21), or with ``rk4_substeps`` the RK4 model of the plant's sub-steps
        (:mod:`auvsim.estimation.rk4`)."""
        ekf = cls(step=lambda x, b, out: dyn.euler_step(x, b, h, out),
                  jac=lambda x, b, A, B: dyn.euler_jacobians(x, b, h, A, B), H=H, R=R, Qn=Qn, x0=x0, cov0=cov0)
        ekf._vehicle = (dyn.P, float(h), np.zeros((3, 4)))
        if rk4_substeps is not None:
            ekf._rk4 = (int(rk4_substeps), np.zeros((4, NX)), np.zeros((4, NX, NX)), np.zeros(NX), np.zeros((NX, NX)),
                        np.zeros((NX, NX)))
        return ekf

    def predict(self, beta: float):
        """Time update with the input applied over the last period."""
        if self._rk4 is not None:
            P, h, jr = self._vehicle
            n, ks, Ks, xs, M, S = self._rk4
            predict_rk4(P, self.x, float(beta), h / n, n, self.cov, self.Qn, self._A, self._xp, self._tmp, ks, Ks, xs, M,
                        S, self._B, jr)
            return
        if self._vehicle is not None:
            P, h, jr = self._vehicle
            predict_vehicle(P, self.x, float(beta), h, self.cov, self.Qn, self._A, self._B, self._xp, self._tmp, jr)
            return
        self.jac(self.x, beta, self._A, self._B)
        self.step(self.x, beta, self._xp)
        self.x[:] = self._xp
        _alg.cov_predict(self._A, self.cov, self.Qn, self._tmp)

    def update(self, y: np.ndarray) -> int:
        """Measurement update (Joseph form, symmetric result); returns the outcome
        (``APPLIED``, ``GATED``, ``NOT_FINITE``, ``S_NOT_PD`` of :mod:`auvsim.estimation.algebra`).
        A rejected measurement leaves the estimate and the covariance as predicted."""
        outcome = _alg.kf_update(self.x, self.cov, self.H, self.R, np.asarray(y, dtype=float), self.innovation,
                                 self._PHt, self._S, self._gain, self._IKH, self._tmp, self.gate, self.nis)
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

    def nees(self, x_true: np.ndarray) -> float:
        """Normalised estimation error squared of the current estimate against the true state."""
        np.subtract(self.x, x_true, out=self._err)
        return _alg.nees(self._err, self.cov, self._L, self._z)

    def step_flags(self, beta: float, y: np.ndarray) -> int:
        """One step of algorithm 4.1's estimator: predict with ``beta``, check the covariance,
        update with ``y``; returns the step's flag bits (:data:`ESTIMATOR_FLAGS`)."""
        self.predict(beta)
        flags = FLAG_REPAIRED if self.check() else 0
        outcome = self.update(y)
        if outcome != APPLIED:
            flags |= FLAG_OF_OUTCOME[outcome]
        return flags
