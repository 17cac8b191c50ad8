"""The REMUS 100 class AUV in the seed paper's eqs. (1)-(12): the default vehicle model, a plain
model like any other (its ``rates`` on the math namespace; auvsim generates its kernels).

The parameters are :class:`auvsim.vehicle.params.VehicleParams` (``auvsim/data/remus100.yaml``)
with the propeller speed ``nu`` [rev/s] that the trim sets (:func:`trim`). With ``V^2 = u^2 + w^2``,
the angle of incidence ``eps = asin(w / V)`` (eq. 4; 0 at rest) and ``a = eps + beta``::

    C_x = -(C_xo + c_w C_zo^2 / (2 pi b_w) a^2)                                  eqs. (5), (8)
    C_z = -(C_zo a + 2.1 a |a|)   (quadratic_lift odd; literal: 2.1 a^2)         eq. (7)
    F_1 = k (C_z sin beta + C_x cos beta),  F_2 = k (C_z cos beta - C_x sin beta)
    k = rho S_w V^2 / 2,  S_w = b_w c_w,  l_x = 0.2 c_w                          eqs. (9)-(11)
    F_3 = -F_2 (l_x cos beta + d_aw) - F_1 l_x sin beta
    T = rho |nu| nu D_p^4 (C_t0 + C_t1 J + C_t2 J^2 + C_t3 J^3),  J = u / |nu D_p|  eq. (12)
    r = (-m q w + u (D_h v)_u + F_1 + T,  m q u + u (D_h v)_w + F_2 - N w,  u (D_h v)_q + F_3 + N D_ap w)
    N = rho |nu| D_p^3 C_n,  v = (u, w, q),  (u_dot, w_dot, q_dot) = M_I^-1 r   eq. (1)
"""

from __future__ import annotations

import math


def rates(m, p, s: dict, beta):
    """``(u_dot, w_dot, q_dot)`` of eq. (1) at the state ``s`` and stern-plane angle ``beta``."""
    u, w, q = s["u"], s["w"], s["q"]
    V2 = u * u + w * w
    V = m.sqrt(m.fmax(V2, 1e-24))
    eps = m.if_else(V2 > 1e-12, m.asin(m.fmin(1.0, m.fmax(-1.0, w / V))), 0.0)  # eq. (4), 0 at rest
    a = eps + beta
    cx = -(p.Cxo + p.cw * p.Czo * p.Czo / (2.0 * math.pi * p.bw) * (a * a))
    cz = -(p.Czo * a + 2.1 * (a * m.fabs(a) if p.quadratic_lift_odd else a * a))
    k = 0.5 * p.rho * p.bw * p.cw * V2
    sb, cb = m.sin(beta), m.cos(beta)
    lx = 0.2 * p.cw
    f1 = k * (cz * sb + cx * cb)
    f2 = k * (cz * cb - cx * sb)
    f3 = -f2 * (lx * cb + p.daw) - f1 * (lx * sb)
    nu, Dp = p.nu, p.Dp
    jden = m.fabs(nu * Dp)
    J = u / m.fmax(jden, 1e-300)
    Ct = p.Ct
    T = m.if_else(
        jden > 0.0,
        p.rho * m.fabs(nu) * nu * (Dp * Dp) * (Dp * Dp) * (Ct[0] + J * (Ct[1] + J * (Ct[2] + J * Ct[3]))),
        0.0,
    )
    nk = p.rho * m.fabs(nu) * (Dp * Dp * Dp) * p.Cn
    D = p.Dh
    l0 = D[0, 0] * u + D[0, 1] * w + D[0, 2] * q
    l1 = D[1, 0] * u + D[1, 1] * w + D[1, 2] * q
    l2 = D[2, 0] * u + D[2, 1] * w + D[2, 2] * q
    r0 = -p.m * q * w + u * l0 + f1 + T
    r1 = p.m * q * u + u * l1 + f2 - nk * w
    r2 = u * l2 + f3 + nk * p.Dap * w
    Mi = p.MI_inv
    return {
        "u": Mi[0, 0] * r0 + Mi[0, 1] * r1 + Mi[0, 2] * r2,
        "w": Mi[1, 0] * r0 + Mi[1, 1] * r1 + Mi[1, 2] * r2,
        "q": Mi[2, 0] * r0 + Mi[2, 1] * r1 + Mi[2, 2] * r2,
    }


def trim(p, cruise_speed_mps: float, surge_rate):
    """The parameters with the propeller speed ``nu`` [rev/s] that makes the surge rate vanish at
    the cruise speed with ``w = q = beta = 0`` (``surge_rate(p)``: u_dot of the model at that state);
    raises ValueError where no propeller speed up to 1e4 rev/s reaches it."""
    import dataclasses

    from scipy.optimize import brentq

    u0 = float(cruise_speed_mps)
    if not u0 > 0:
        raise ValueError("cruise speed must be > 0")

    def rate(nu):
        return surge_rate(dataclasses.replace(p, nu=float(nu)))

    hi = 1.0
    while rate(hi) <= 0:
        hi *= 2.0
        if hi > 1e4:
            raise ValueError(f"no propeller speed up to 1e4 rev/s reaches {u0} m/s")
    return dataclasses.replace(p, nu=float(brentq(rate, 0.0, hi, xtol=1e-12, rtol=1e-14)))
