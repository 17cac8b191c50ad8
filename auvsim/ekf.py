"""Extended Kalman Filter on the discrete model (step 1 of algorithm 4.1).

Generic over the model: ``step(x, beta, out)`` gives ``x_{k+1}`` and
``jac(x, beta, A, B)`` its Jacobian ``A``; measurements are linear, ``y = H x + v``
(all of auvsim's sensors are). On a linear model the filter is exactly the
linear Kalman filter.
"""

from __future__ import annotations

import numpy as np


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
        self._I = np.eye(n)
        self.innovation = np.zeros(H.shape[0])

    def predict(self, beta: float):
        """Time update with the input applied over the last period."""
        self.jac(self.x, beta, self._A, self._B)
        self.step(self.x, beta, self._xp)
        self.x[:] = self._xp
        A = self._A
        self.P = A @ self.P @ A.T + self.Qn

    def update(self, y: np.ndarray):
        """Measurement update (Joseph form, symmetric result)."""
        H, P = self.H, self.P
        np.subtract(y, H @ self.x, out=self.innovation)
        S = H @ P @ H.T + self.R
        K = np.linalg.solve(S, H @ P).T
        self.x += K @ self.innovation
        IKH = self._I - K @ H
        P = IKH @ P @ IKH.T + K @ self.R @ K.T
        self.P = 0.5 * (P + P.T)
