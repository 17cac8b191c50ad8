"""The "real world": eqs. (1)-(17) integrated by fixed-step RK4 with sub-steps.

The plant carries the vehicle's state ``x = (u, w, q, theta, kappa, x_f, ...)`` plus
the earth-frame position of eq. (2) and the floor angle theta* (eq. 15):
``z = (x, X, Z, theta*)`` with ``X`` along track [m], ``Z`` height above the
earth origin, up [m], ``theta*`` [rad]. The absolute pitch is
``theta_c = theta + theta*``; with ``Z`` up, eq. (2) gives
``X_dot = u cos(theta_c) + w sin(theta_c)`` and ``Z_dot = u sin(theta_c) - w cos(theta_c)``.
The floor under the vehicle is drawn at ``Z - (kappa + reference altitude)``.
For a profile floor ``x_f`` is algebraic (eq. 16 from the profile, see
:mod:`auvsim.seafloor.base`); otherwise it obeys eq. (13).
"""

from __future__ import annotations

import math

import numpy as np

from ..core.fnptr import call
from ..core.jit import kernel
from ..seafloor import SeaFloor
from ..seafloor.base import floor_term
from ..vehicle.codegen import K_PLANT
from ..vehicle.state import ITH, IU, IW, IXF


@kernel(inline=True)
def plant_deriv(vm, z, beta, xi, profiled, fp, zz, out):
    """``z_dot`` of the plant state (nx + 3,) into ``out``: the vehicle model's ``plant`` kernel
    (:mod:`auvsim.vehicle.codegen`); for a profile floor at ``z`` with ``x_f`` set from the
    profile (in the scratch copy ``zz``) and held (its rate 0)."""
    P, fns = vm
    nz = z.shape[0]
    if profiled:
        for i in range(nz):
            zz[i] = z[i]
        thc = z[ITH] + z[nz - 1]
        zz[IXF] = floor_term(fp, z[nz - 3], z[IU] * math.cos(thc) + z[IW] * math.sin(thc))
        call(fns[K_PLANT], (P, zz, beta, xi, out))
        out[IXF] = 0.0  # x_f is algebraic for a profile floor
    else:
        call(fns[K_PLANT], (P, z, beta, xi, out))


@kernel
def plant_step(vm, z, beta, xi, dt, substeps, profiled, fp, work):
    """Advance the plant state ``z`` (nx + 3,) in place by ``dt`` with ``substeps`` RK4 steps of
    the vehicle model ``vm = (P, fns)``. ``work`` (6, nx + 3) is scratch."""
    nz = z.shape[0]
    h = dt / substeps
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    zz = work[5]
    for _ in range(substeps):
        plant_deriv(vm, z, beta, xi, profiled, fp, zz, k1)
        for i in range(nz):
            tmp[i] = z[i] + 0.5 * h * k1[i]
        plant_deriv(vm, tmp, beta, xi, profiled, fp, zz, k2)
        for i in range(nz):
            tmp[i] = z[i] + 0.5 * h * k2[i]
        plant_deriv(vm, tmp, beta, xi, profiled, fp, zz, k3)
        for i in range(nz):
            tmp[i] = z[i] + h * k3[i]
        plant_deriv(vm, tmp, beta, xi, profiled, fp, zz, k4)
        for i in range(nz):
            z[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    if profiled:
        thc = z[ITH] + z[nz - 1]
        z[IXF] = floor_term(fp, z[nz - 3], z[IU] * math.cos(thc) + z[IW] * math.sin(thc))
    return z


class Plant:
    """Fixed-step RK4 over one control period ``dt`` in ``substeps`` equal steps of the vehicle
    ``dyn`` (:class:`auvsim.vehicle.dynamics.Dynamics`, any model), state ``z = (x, X, Z, theta*)``.

    The floor noise ``xi`` is held constant over the period (zero-order hold).
    All work arrays are allocated once; the arithmetic is :func:`plant_step`.
    """

    def __init__(self, dyn, floor: SeaFloor, dt: float, substeps: int):
        self.dyn, self.floor = dyn, floor
        self.dt, self.substeps = float(dt), int(substeps)
        self.profiled = floor.is_profile
        self.fp = floor.profile()
        self._work = np.zeros((6, dyn.nx + 3))

    def step(self, z: np.ndarray, beta: float, xi: float) -> np.ndarray:
        """Advance ``z`` in place by one control period; returns ``z``."""
        return plant_step(
            self.dyn.vm, z, float(beta), float(xi), self.dt, self.substeps, self.profiled, self.fp, self._work
        )

    def kernel_args(self) -> tuple:
        """What :func:`plant_step` takes after ``beta`` and ``xi``, with the model first:
        ``(vm, dt, substeps, profiled, fp, work)`` (for compiled callers, e.g. :mod:`auvsim.loop.between_steps`)."""
        return (self.dyn.vm, self.dt, self.substeps, self.profiled, self.fp, self._work)


def make_plant(dyn, floor: SeaFloor, dt: float, substeps: int) -> Plant:
    """The plant of the vehicle ``dyn`` over ``floor``."""
    return Plant(dyn, floor, dt, substeps)
