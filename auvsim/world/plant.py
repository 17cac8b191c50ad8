"""The "real world": eqs. (1)-(17) integrated by fixed-step RK4 with sub-steps.

The plant carries the paper's state ``x = (u, w, q, theta, kappa, x_f)`` plus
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

from ..core.jit import kernel
from ..seafloor import SeaFloor
from ..seafloor.base import floor_term
from ..vehicle import NX, Dynamics
from ..vehicle.equations import f_cont
from ..vehicle.state import ITH, IU, IW, IXF

NZ = NX + 3
IX, IZ, ITS = NX, NX + 1, NX + 2


@kernel(inline=True)
def plant_deriv(P, z, beta, xi, profiled, fp, xv, fv, out, jr):
    """``z_dot`` of the plant state (9,) into ``out``; ``xv``, ``fv`` (6,) and ``jr`` scratch."""
    for i in range(NX):
        xv[i] = z[i]
    u = xv[IU]
    w = xv[IW]
    thc = xv[ITH] + z[ITS]
    cth = math.cos(thc)
    sth = math.sin(thc)
    Xdot = u * cth + w * sth
    if profiled:
        xv[IXF] = floor_term(fp, z[IX], Xdot)
    f_cont(P, xv, beta, xi, fv, jr)
    for i in range(NX):
        out[i] = fv[i]
    if profiled:
        out[IXF] = 0.0  # x_f is algebraic for a profile floor
    out[IX] = Xdot
    out[IZ] = u * sth - w * cth
    out[ITS] = -xv[IXF]


@kernel
def plant_step(P, z, beta, xi, dt, substeps, profiled, fp, work, jr):
    """Advance the plant state ``z`` (9,) in place by ``dt`` with ``substeps`` RK4 steps.
    ``work`` (7, 9) and ``jr`` (3, 4) are scratch arrays."""
    h = dt / substeps
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    xv = work[5, :NX]
    fv = work[6, :NX]
    for _ in range(substeps):
        plant_deriv(P, z, beta, xi, profiled, fp, xv, fv, k1, jr)
        for i in range(NZ):
            tmp[i] = z[i] + 0.5 * h * k1[i]
        plant_deriv(P, tmp, beta, xi, profiled, fp, xv, fv, k2, jr)
        for i in range(NZ):
            tmp[i] = z[i] + 0.5 * h * k2[i]
        plant_deriv(P, tmp, beta, xi, profiled, fp, xv, fv, k3, jr)
        for i in range(NZ):
            tmp[i] = z[i] + h * k3[i]
        plant_deriv(P, tmp, beta, xi, profiled, fp, xv, fv, k4, jr)
        for i in range(NZ):
            z[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    if profiled:
        thc = z[ITH] + z[ITS]
        z[IXF] = floor_term(fp, z[IX], z[IU] * math.cos(thc) + z[IW] * math.sin(thc))
    return z


class Plant:
    """Fixed-step RK4 over one control period ``dt`` in ``substeps`` equal steps.

    The floor noise ``xi`` is held constant over the period (zero-order hold).
    All work arrays are allocated once; the arithmetic is :func:`plant_step`.
    """

    compiled = True

    def __init__(self, dyn: Dynamics, floor: SeaFloor, dt: float, substeps: int):
        self.dyn, self.floor = dyn, floor
        self.dt, self.substeps = float(dt), int(substeps)
        self.profiled = floor.is_profile
        self.fp = floor.profile()
        self._work = np.zeros((7, NZ))
        self._jr = np.zeros((3, 4))

    def step(self, z: np.ndarray, beta: float, xi: float) -> np.ndarray:
        """Advance ``z`` in place by one control period; returns ``z``."""
        return plant_step(self.dyn.P, z, float(beta), float(xi), self.dt, self.substeps, self.profiled, self.fp,
                          self._work, self._jr)

    def kernel_args(self) -> tuple:
        """What :func:`plant_step` takes after ``beta`` and ``xi``, with the parameters first:
        ``(P, dt, substeps, profiled, fp, work, jr)`` (for compiled callers, e.g. :mod:`auvsim.loop.between_steps`)."""
        return (self.dyn.P, self.dt, self.substeps, self.profiled, self.fp, self._work, self._jr)


class GenericPlant:
    """The plant of a composed vehicle model (:class:`auvsim.vehicle.composed.ComposedDynamics`):
    the same RK4 over one control period in ``substeps`` steps, the floor noise held, with the
    state ``z = (x, X, Z, theta*)`` (nx + 3). A floor that obeys eq. (13) is one CasADi call per
    period; for a profile floor ``x_f`` is algebraic (set from the profile at every stage, as
    :func:`plant_deriv` does) and the stages are evaluated one by one."""

    compiled = False

    def __init__(self, dyn, floor: SeaFloor, dt: float, substeps: int):
        self.dyn, self.floor = dyn, floor
        self.dt, self.substeps = float(dt), int(substeps)
        self.profiled = floor.is_profile
        self.fp = floor.profile()
        self.nx = dyn.nx
        if self.profiled:
            self._deriv = dyn.plant_derivative()
        else:
            self._period = dyn.plant_period(self.dt, self.substeps)

    def _algebraic_xf(self, z: np.ndarray) -> None:
        nx = self.nx
        thc = z[ITH] + z[nx + 2]
        z[IXF] = floor_term(self.fp, z[nx], z[IU] * math.cos(thc) + z[IW] * math.sin(thc))

    def step(self, z: np.ndarray, beta: float, xi: float) -> np.ndarray:
        """Advance ``z`` in place by one control period; returns ``z``."""
        if not self.profiled:
            z[:] = np.asarray(self._period(z, float(beta), float(xi))).reshape(z.shape)
            return z
        h = self.dt / self.substeps
        d = self._deriv

        def rate(zs):
            zs = zs.copy()
            self._algebraic_xf(zs)
            k = np.asarray(d(zs, float(beta), float(xi))).reshape(z.shape)
            k[IXF] = 0.0  # x_f is algebraic for a profile floor
            return k

        for _ in range(self.substeps):
            k1 = rate(z)
            k2 = rate(z + 0.5 * h * k1)
            k3 = rate(z + 0.5 * h * k2)
            k4 = rate(z + h * k3)
            z += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self._algebraic_xf(z)
        return z


def make_plant(dyn, floor: SeaFloor, dt: float, substeps: int):
    """:class:`Plant` for the compiled model (``dyn.compiled``), else :class:`GenericPlant`."""
    return (Plant if getattr(dyn, "compiled", False) else GenericPlant)(dyn, floor, dt, substeps)
