"""Extended Kalman Filter on the discrete model (step 1 of algorithm 4.1).

Generic over the model: ``step(x, beta, out)`` gives ``x_{k+1}`` and
``jac(x, beta, A, B)`` its Jacobian ``A``; measurements are linear, ``y = H x + v``
(all of auvsim's sensors are). On a linear model the filter is exactly the
linear Kalman filter.
"""

from __future__ import annotations

import numpy as np

from . import kernels as _k


UPDATE_CODES = {0: "applied", 1: "rejected by the innovation gate", 2: "measurement not finite",
                3: "innovation covariance not positive definite"}


class EKF:
    def __init__(self, step, jac, H: np.ndarray, R: np.ndarray, Qn: np.ndarray, x0: np.ndarray, P0: np.ndarray):
        n = x0.size
        self.step, self.jac = step, jac
        self.H, self.R, self.Qn = H, R, Qn
        self.x = x0.astype(float).copy()
        self.P = P0.astype(float).copy()
        self._xp = np.zeros(n)
        self._A = np.zeros((n, n))
        self._B = np.zeros(n)
        m = H.shape[0]
        self.H = np.ascontiguousarray(H, dtype=float)
        self.R = np.ascontiguousarray(R, dtype=float)
        self.Qn = np.ascontiguousarray(Qn, dtype=float)
        self.innovation = np.zeros(m)
        self._tmp = np.zeros((n, n))
        self._IKH = np.zeros((n, n))
        self._PHt = np.zeros((n, m))
        self._S = np.zeros((m, m))
        self._K = np.zeros((n, m))
        self.repairs = 0
        self.P0 = self.P.copy()
        self.gate = 0.0  # normalised-innovation-squared threshold; <= 0: no gate
        self._vehicle = None

    @classmethod
    def for_vehicle(cls, dyn, h: float, H, R, Qn, x0, P0) -> EKF:
        """An EKF on the vehicle's Euler model (eqs. 20-21) whose time update is one compiled call."""
        ekf = cls(step=lambda x, b, out: dyn.euler_step(x, b, h, out),
                  jac=lambda x, b, A, B: dyn.euler_jacobians(x, b, h, A, B), H=H, R=R, Qn=Qn, x0=x0, P0=P0)
        ekf._vehicle = (dyn.P, float(h), np.zeros((3, 4)))
        return ekf

    def predict(self, beta: float):
        """Time update with the input applied over the last period."""
        if self._vehicle is not None:
            P, h, jr = self._vehicle
            _k.ekf_predict_vehicle(P, self.x, float(beta), h, self.P, self.Qn, self._A, self._B, self._xp, self._tmp, jr)
            return
        self.jac(self.x, beta, self._A, self._B)
        self.step(self.x, beta, self._xp)
        self.x[:] = self._xp
        _k.cov_predict(self._A, self.P, self.Qn, self._tmp)

    def update(self, y: np.ndarray) -> int:
        """Measurement update (Joseph form, symmetric result); see :data:`UPDATE_CODES`.
        A rejected measurement leaves the estimate and the covariance as predicted."""
        code = _k.kf_update(self.x, self.P, self.H, self.R, np.asarray(y, dtype=float), self.innovation,
                            self._PHt, self._S, self._K, self._IKH, self._tmp, self.gate)
        if code == 3:  # innovation covariance not PD: the state covariance is broken
            self.repair()
        return code

    def check(self) -> bool:
        """Repair the covariance if it is not finite, symmetric and positive definite; True if repaired."""
        if _k.is_spd(self.P, self._tmp):
            return False
        self.repair()
        return True

    def repair(self) -> None:
        """Make the covariance symmetric positive definite again (eigenvalues floored), or
        reset it to the initial covariance if it is not finite; counted in ``repairs``."""
        self.repairs += 1
        P = self.P
        if not np.all(np.isfinite(P)):
            P[:] = self.P0
            return
        S = 0.5 * (P + P.T)
        w, V = np.linalg.eigh(S)
        floor = 1e-12 * max(1.0, float(np.max(np.abs(w))))
        P[:] = (V * np.maximum(w, floor)) @ V.T
        P[:] = 0.5 * (P + P.T)
