"""The "real world": eqs. (1)-(17) integrated by fixed-step RK4 with sub-steps.

The plant carries the paper's state ``x = (u, w, q, theta, kappa, x_f)`` plus
the earth-frame position of eq. (2) and the floor angle theta* (eq. 15):
``z = (x, X, Z, theta*)`` with ``X`` along track [m], ``Z`` height above the
earth origin, up [m], ``theta*`` [rad]. The absolute pitch is
``theta_c = theta + theta*``; with ``Z`` up, eq. (2) gives
``X_dot = u cos(theta_c) + w sin(theta_c)`` and ``Z_dot = u sin(theta_c) - w cos(theta_c)``.
The floor under the vehicle is drawn at ``Z - (kappa + reference altitude)``.
"""

from __future__ import annotations

import math

import numpy as np

from .seafloor import SeaFloor
from .vehicle import NX, Dynamics

NZ = NX + 3
IX, IZ, ITS = NX, NX + 1, NX + 2


class Plant:
    """Fixed-step RK4 over one control period ``dt`` in ``substeps`` equal steps.

    The floor noise ``xi`` is held constant over the period (zero-order hold).
    All work arrays are allocated once.
    """

    def __init__(self, dyn: Dynamics, floor: SeaFloor, dt: float, substeps: int):
        self.dyn, self.floor = dyn, floor
        self.dt, self.substeps = dt, substeps
        self.h = dt / substeps
        self._k = np.zeros((4, NZ))
        self._tmp = np.zeros(NZ)
        self._xv = np.zeros(NX)
        self._fv = np.zeros(NX)

    def deriv(self, z: np.ndarray, beta: float, xi: float, out: np.ndarray) -> np.ndarray:
        xv = self._xv
        xv[:] = z[:NX]
        u, w, th = xv[0], xv[1], xv[3]
        thc = th + z[ITS]
        cth, sth = math.cos(thc), math.sin(thc)
        Xdot = u * cth + w * sth
        fprof = self.floor.f_of_position(z[IX], Xdot)
        if fprof is not None:
            xv[5] = fprof
        self.dyn.f(xv, beta, xi, self._fv)
        out[:NX] = self._fv
        if fprof is not None:
            out[5] = 0.0  # x_f is algebraic for a profile floor
        out[IX] = Xdot
        out[IZ] = u * sth - w * cth
        out[ITS] = -xv[5]
        return out

    def step(self, z: np.ndarray, beta: float, xi: float) -> np.ndarray:
        """Advance ``z`` in place by one control period; returns ``z``."""
        k, tmp, h = self._k, self._tmp, self.h
        for _ in range(self.substeps):
            self.deriv(z, beta, xi, k[0])
            np.multiply(k[0], 0.5 * h, out=tmp)
            tmp += z
            self.deriv(tmp, beta, xi, k[1])
            np.multiply(k[1], 0.5 * h, out=tmp)
            tmp += z
            self.deriv(tmp, beta, xi, k[2])
            np.multiply(k[2], h, out=tmp)
            tmp += z
            self.deriv(tmp, beta, xi, k[3])
            k[1] *= 2.0
            k[2] *= 2.0
            k[0] += k[1]
            k[0] += k[2]
            k[0] += k[3]
            k[0] *= h / 6.0
            z += k[0]
        if self.floor.f_of_position(0.0, 0.0) is not None:
            thc = z[3] + z[ITS]
            z[5] = self.floor.f_of_position(z[IX], z[0] * math.cos(thc) + z[1] * math.sin(thc))
        return z
