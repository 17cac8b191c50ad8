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

import numpy as np

from .seafloor import SeaFloor, SinusoidFloor, TableFloor
from .vehicle import NX, Dynamics

NZ = NX + 3
IX, IZ, ITS = NX, NX + 1, NX + 2


def floor_kernel_args(floor: SeaFloor) -> tuple[int, np.ndarray]:
    """``(kind, params)`` of a floor for :func:`auvsim.kernels.plant_step`: 0 state-driven
    (eq. 13), 1 sinusoid ``(amplitude, wavenumber)``, 2 packed piecewise cubic."""
    if isinstance(floor, SinusoidFloor):
        return 1, np.array([floor.amplitude_m, floor.k])
    if isinstance(floor, TableFloor):
        s = floor._s
        n = s.c.shape[1]
        return 2, np.concatenate([[float(n)], s.x, s.c[0], s.c[1], s.c[2], s.c[3]])
    return 0, np.zeros(1)


class Plant:
    """Fixed-step RK4 over one control period ``dt`` in ``substeps`` equal steps.

    The floor noise ``xi`` is held constant over the period (zero-order hold).
    All work arrays are allocated once; the arithmetic is :func:`auvsim.kernels.plant_step`.
    """

    def __init__(self, dyn: Dynamics, floor: SeaFloor, dt: float, substeps: int):
        from . import kernels

        self.dyn, self.floor = dyn, floor
        self.dt, self.substeps = float(dt), int(substeps)
        self.kind, self.fp = floor_kernel_args(floor)
        self._work = np.zeros((7, NZ))
        self._jr = np.zeros((3, 4))
        self._step = kernels.plant_step

    def step(self, z: np.ndarray, beta: float, xi: float) -> np.ndarray:
        """Advance ``z`` in place by one control period; returns ``z``."""
        return self._step(self.dyn.P, z, float(beta), float(xi), self.dt, self.substeps, self.kind, self.fp,
                          self._work, self._jr)
