"""The vehicle's equations, written once: eqs. (1)-(13), (19)-(21) and their Jacobians.

Plain Python on scalars and arrays, compiled by :func:`auvsim.core.jit.kernel`.
The same source serves three uses:

* compiled (or interpreted) numbers: :func:`forces`, :func:`f_cont`,
  :func:`jac_cont`, :func:`euler_step_jac` and the plant's RK4
  (:mod:`auvsim.world.plant`);
* symbols: :mod:`auvsim.vehicle.symbolic` runs the uncompiled code of
  :func:`forces` and :func:`derivatives` on CasADi symbols for NMPC.
  Everything that differs between numbers and symbols is behind the module
  name ``math`` and the helper :func:`incidence`, which the symbolic twin
  replaces; branches test parameters only, never states.

``P`` is the parameter vector of :func:`auvsim.vehicle.params.pack_params`.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.jit import kernel
from .params import (P_AF, P_BF, P_CT, P_CXO, P_CZO, P_DAP, P_DAW, P_DH, P_JDEN, P_KDRAG, P_KLIFT, P_LX, P_MASS,
                     P_MINV, P_NORMAL, P_ODD, P_THRUST)
from .state import IK, IQ, ITH, IU, IW, IXF, NX

# Structural non-zeros of the Euler step's Jacobian I + h df/dx (eq. 27), row i = state i:
# u, w, q depend on u, w, q; theta on q, theta, x_f; kappa on u, w, theta, kappa; x_f on x_f.
# The condensed QP's sparse recursion (auvsim.mpc.condensed) is written for it and checks it.
STEP_JACOBIAN_PATTERN = np.zeros((NX, NX), dtype=np.bool_)
STEP_JACOBIAN_PATTERN[:3, :3] = True
STEP_JACOBIAN_PATTERN[ITH, [IQ, ITH, IXF]] = True
STEP_JACOBIAN_PATTERN[IK, [IU, IW, ITH, IK]] = True
STEP_JACOBIAN_PATTERN[IXF, IXF] = True


@kernel(inline=True)
def incidence(u, w):
    """Angle of incidence eps = asin(w / V) (eq. 4) and its partial derivatives; 0 at rest."""
    V2 = u * u + w * w
    if V2 > 1e-12:
        V = math.sqrt(V2)
        s = w / V
        if s > 1.0:
            s = 1.0
        elif s < -1.0:
            s = -1.0
        sgn = 1.0 if u >= 0.0 else -1.0
        return math.asin(s), -w * sgn / V2, abs(u) / V2
    return 0.0, 0.0, 0.0


@kernel(inline=True)
def forces(P, u, w, q, beta, jr, want_jac):
    """Right-hand side of eq. (1) before M_I^-1: rigid-body and damping terms, rudder lift
    and drag (eqs. 4-11) and propeller (eq. 12). Returns (r0, r1, r2); if ``want_jac``,
    fills ``jr`` (3, 4) with d r_i / d (u, w, q, beta)."""
    m = P[P_MASS]
    V2 = u * u + w * w
    eps, deps_du, deps_dw = incidence(u, w)
    a = eps + beta
    cx = -(P[P_CXO] + P[P_KDRAG] * a * a)
    dcx = -2.0 * P[P_KDRAG] * a
    if P[P_ODD] != 0.0:
        cz = -(P[P_CZO] * a + 2.1 * a * abs(a))
        dcz = -(P[P_CZO] + 4.2 * abs(a))
    else:
        cz = -(P[P_CZO] * a + 2.1 * a * a)
        dcz = -(P[P_CZO] + 4.2 * a)
    k = P[P_KLIFT] * V2
    sb = math.sin(beta)
    cb = math.cos(beta)
    lx = P[P_LX]
    daw = P[P_DAW]
    g1 = cz * sb + cx * cb
    g2 = cz * cb - cx * sb
    f1 = k * g1
    f2 = k * g2
    f3 = -f2 * (lx * cb + daw) - f1 * (lx * sb)
    # propeller (eq. 12)
    if P[P_JDEN] == 0.0:
        T = 0.0
        dT_du = 0.0
    else:
        J = u / P[P_JDEN]
        T = P[P_THRUST] * (P[P_CT] + J * (P[P_CT + 1] + J * (P[P_CT + 2] + J * P[P_CT + 3])))
        dT_du = P[P_THRUST] * (P[P_CT + 1] + J * (2.0 * P[P_CT + 2] + 3.0 * P[P_CT + 3] * J)) / P[P_JDEN]
    nk = P[P_NORMAL]
    Fz = -nk * w
    Mp = nk * P[P_DAP] * w
    d00, d01, d02 = P[P_DH], P[P_DH + 1], P[P_DH + 2]
    d10, d11, d12 = P[P_DH + 3], P[P_DH + 4], P[P_DH + 5]
    d20, d21, d22 = P[P_DH + 6], P[P_DH + 7], P[P_DH + 8]
    l0 = d00 * u + d01 * w + d02 * q
    l1 = d10 * u + d11 * w + d12 * q
    l2 = d20 * u + d21 * w + d22 * q
    r0 = -m * q * w + u * l0 + f1 + T
    r1 = m * q * u + u * l1 + f2 + Fz
    r2 = u * l2 + f3 + Mp
    if want_jac:
        dg1 = dcz * sb + dcx * cb
        dg2 = dcz * cb - dcx * sb
        dk_du = 2.0 * P[P_KLIFT] * u
        dk_dw = 2.0 * P[P_KLIFT] * w
        d1u = dk_du * g1 + k * dg1 * deps_du
        d1w = dk_dw * g1 + k * dg1 * deps_dw
        d1b = k * (dg1 + cz * cb - cx * sb)
        d2u = dk_du * g2 + k * dg2 * deps_du
        d2w = dk_dw * g2 + k * dg2 * deps_dw
        d2b = k * (dg2 - cz * sb - cx * cb)
        arm = lx * cb + daw
        d3u = -d2u * arm - d1u * (lx * sb)
        d3w = -d2w * arm - d1w * (lx * sb)
        d3b = -d2b * arm - d1b * (lx * sb) + f2 * lx * sb - f1 * lx * cb
        jr[0, 0] = d00 * u + l0 + d1u + dT_du
        jr[0, 1] = -m * q + u * d01 + d1w
        jr[0, 2] = -m * w + u * d02
        jr[0, 3] = d1b
        jr[1, 0] = m * q + d10 * u + l1 + d2u
        jr[1, 1] = u * d11 + d2w - nk
        jr[1, 2] = m * u + u * d12
        jr[1, 3] = d2b
        jr[2, 0] = d20 * u + l2 + d3u
        jr[2, 1] = u * d21 + d3w + nk * P[P_DAP]
        jr[2, 2] = u * d22
        jr[2, 3] = d3b
    return r0, r1, r2


@kernel(inline=True)
def derivatives(P, x, r0, r1, r2, xi, out):
    """``x_dot`` of eq. (19) from the forces (r0, r1, r2) into ``out`` (6,): eq. (1) solved for
    the accelerations, pitch (eq. 15 with the floor term C_f x_f, C_f = 1), altitude (eq. 17)
    and the sea-floor filter (eq. 13) driven by the unit noise ``xi``."""
    th = x[ITH]
    out[IU] = P[P_MINV] * r0 + P[P_MINV + 1] * r1 + P[P_MINV + 2] * r2
    out[IW] = P[P_MINV + 3] * r0 + P[P_MINV + 4] * r1 + P[P_MINV + 5] * r2
    out[IQ] = P[P_MINV + 6] * r0 + P[P_MINV + 7] * r1 + P[P_MINV + 8] * r2
    out[ITH] = x[IQ] + x[IXF]
    out[IK] = x[IU] * math.sin(th) - x[IW] * math.cos(th)
    out[IXF] = P[P_AF] * x[IXF] + P[P_BF] * xi
    return out


@kernel(inline=True)
def jacobian(P, x, jr, A, B):
    """Continuous Jacobians ``df/dx`` (6, 6) into ``A`` and ``df/dbeta`` (6,) into ``B`` from the
    force Jacobian ``jr`` that :func:`forces` filled at ``x``."""
    u = x[IU]
    w = x[IW]
    th = x[ITH]
    A[:, :] = 0.0
    for i in range(3):
        for j in range(3):
            A[i, j] = (P[P_MINV + 3 * i] * jr[0, j] + P[P_MINV + 1 + 3 * i] * jr[1, j]
                       + P[P_MINV + 2 + 3 * i] * jr[2, j])
        B[i] = P[P_MINV + 3 * i] * jr[0, 3] + P[P_MINV + 1 + 3 * i] * jr[1, 3] + P[P_MINV + 2 + 3 * i] * jr[2, 3]
    B[ITH] = 0.0
    B[IK] = 0.0
    B[IXF] = 0.0
    A[ITH, IQ] = 1.0
    A[ITH, IXF] = 1.0
    st = math.sin(th)
    ct = math.cos(th)
    A[IK, IU] = st
    A[IK, IW] = -ct
    A[IK, ITH] = u * ct + w * st
    A[IXF, IXF] = P[P_AF]
    return A, B


@kernel
def f_cont(P, x, beta, xi, out, jr):
    """``x_dot = f(x, beta, xi)`` of eq. (19) into ``out`` (6,); ``jr`` (3, 4) scratch."""
    r0, r1, r2 = forces(P, x[IU], x[IW], x[IQ], beta, jr, False)
    return derivatives(P, x, r0, r1, r2, xi, out)


@kernel
def jac_cont(P, x, beta, A, B, jr):
    """Continuous Jacobians ``df/dx`` (6, 6) into ``A`` and ``df/dbeta`` (6,) into ``B``."""
    forces(P, x[IU], x[IW], x[IQ], beta, jr, True)
    return jacobian(P, x, jr, A, B)


@kernel(inline=True)
def euler_step_jac(P, x, beta, h, out, A, B, jr):
    """The internal model of eqs. (20)-(21), ``x+ = x + h f(x, beta, 0)``, into ``out`` (may not
    alias ``x``), and its Jacobians ``I + h df/dx`` into ``A`` and ``h df/dbeta`` into ``B``
    (eq. 27), from one evaluation of the forces."""
    r0, r1, r2 = forces(P, x[IU], x[IW], x[IQ], beta, jr, True)
    derivatives(P, x, r0, r1, r2, 0.0, out)
    jacobian(P, x, jr, A, B)
    for i in range(NX):
        out[i] = x[i] + h * out[i]
        for j in range(NX):
            A[i, j] *= h
        A[i, i] += 1.0
        B[i] *= h
