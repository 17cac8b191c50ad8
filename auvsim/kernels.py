"""The hot loop's arithmetic: vehicle dynamics and Jacobians, RK4, the LTV rollout,
the condensed QP, and the Kalman filter's covariance algebra.

Each function is plain Python on scalars and NumPy arrays. When numba is
installed (and ``AUVSIM_NUMBA`` is not ``0``) the same functions are compiled
(``cache=True``; no fastmath, so IEEE semantics are kept); otherwise they run
as written, the pure-Python path. Tests check that both give the same numbers.

Vehicle parameter vector ``P`` (float64), built by :func:`pack_params`:

====  ================================  ====  ================================
idx   meaning                           idx   meaning
====  ================================  ====  ================================
0     m [kg]                            25    1 if the quadratic lift is odd
1-9   M_I^-1, row-major                 26    rho |nu| nu D_p^4 (thrust scale)
10-18 D_h, row-major                    27    rho |nu| D_p^3 C_n (normal force)
19    0.5 rho S_w                       28    |nu D_p| (J_p denominator)
20    c_w C_zow^2 / (2 pi b_w)          29-32 C_t0 .. C_t3
21    C_zow [1/rad]                     33    D_ap [m]
22    C_xow                             34    a_f = -1 / tau_f [1/s]
23    0.2 c_w [m]                       35    b_f = sigma_f sqrt(2 / tau_f)
24    d_aw [m]
====  ================================  ====  ================================
"""

from __future__ import annotations

import math
import os

import numpy as np

NP = 36

try:  # pragma: no cover - exercised in both states by the test suite
    if os.environ.get("AUVSIM_NUMBA", "1") == "0":
        raise ImportError
    import numba

    def _jit(fn):
        return numba.njit(cache=True, nogil=True)(fn)

    COMPILED = True
except ImportError:  # pragma: no cover
    def _jit(fn):
        return fn

    COMPILED = False


def pack_params(p, nu: float, tau_f: float, sigma_f: float) -> np.ndarray:
    """The parameter vector of a :class:`auvsim.vehicle.VehicleParams` at propeller speed ``nu``."""
    P = np.zeros(NP)
    P[0] = p.m
    P[1:10] = np.asarray(p.MI_inv, dtype=float).reshape(9)
    P[10:19] = np.asarray(p.Dh, dtype=float).reshape(9)
    P[19] = 0.5 * p.rho * p.bw * p.cw
    P[20] = p.cw * p.Czo**2 / (2.0 * math.pi * p.bw)
    P[21] = p.Czo
    P[22] = p.Cxo
    P[23] = 0.2 * p.cw
    P[24] = p.daw
    P[25] = 1.0 if p.quadratic_lift_odd else 0.0
    P[26] = p.rho * abs(nu) * nu * p.Dp**4
    P[27] = p.rho * abs(nu) * p.Dp**3 * p.Cn
    P[28] = abs(nu * p.Dp)
    P[29:33] = p.Ct
    P[33] = p.Dap
    if math.isfinite(tau_f):
        P[34] = -1.0 / tau_f
        P[35] = sigma_f * math.sqrt(2.0 / tau_f)
    return P


@_jit
def rhs(P, u, w, q, beta, jr, want_jac):
    """Right-hand side of eq. (1) (forces and moment before M_I^-1): returns (r0, r1, r2);
    if ``want_jac``, fills ``jr`` (3, 4) with d r_i / d (u, w, q, beta)."""
    m = P[0]
    V2 = u * u + w * w
    if V2 > 1e-12:
        V = math.sqrt(V2)
        s = w / V
        if s > 1.0:
            s = 1.0
        elif s < -1.0:
            s = -1.0
        eps = math.asin(s)
        sgn = 1.0 if u >= 0.0 else -1.0
        deps_du = -w * sgn / V2
        deps_dw = abs(u) / V2
    else:
        eps = 0.0
        deps_du = 0.0
        deps_dw = 0.0
    a = eps + beta
    cx = -(P[22] + P[20] * a * a)
    dcx = -2.0 * P[20] * a
    if P[25] != 0.0:
        cz = -(P[21] * a + 2.1 * a * abs(a))
        dcz = -(P[21] + 4.2 * abs(a))
    else:
        cz = -(P[21] * a + 2.1 * a * a)
        dcz = -(P[21] + 4.2 * a)
    k = P[19] * V2
    sb = math.sin(beta)
    cb = math.cos(beta)
    lx = P[23]
    daw = P[24]
    g1 = cz * sb + cx * cb
    g2 = cz * cb - cx * sb
    f1 = k * g1
    f2 = k * g2
    f3 = -f2 * (lx * cb + daw) - f1 * (lx * sb)
    # propeller (eq. 12)
    if P[28] == 0.0:
        T = 0.0
        dT_du = 0.0
    else:
        J = u / P[28]
        T = P[26] * (P[29] + J * (P[30] + J * (P[31] + J * P[32])))
        dT_du = P[26] * (P[30] + J * (2.0 * P[31] + 3.0 * P[32] * J)) / P[28]
    nk = P[27]
    Fz = -nk * w
    Mp = nk * P[33] * w
    d00, d01, d02 = P[10], P[11], P[12]
    d10, d11, d12 = P[13], P[14], P[15]
    d20, d21, d22 = P[16], P[17], P[18]
    l0 = d00 * u + d01 * w + d02 * q
    l1 = d10 * u + d11 * w + d12 * q
    l2 = d20 * u + d21 * w + d22 * q
    r0 = -m * q * w + u * l0 + f1 + T
    r1 = m * q * u + u * l1 + f2 + Fz
    r2 = u * l2 + f3 + Mp
    if want_jac:
        dg1 = dcz * sb + dcx * cb
        dg2 = dcz * cb - dcx * sb
        dk_du = 2.0 * P[19] * u
        dk_dw = 2.0 * P[19] * w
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
        jr[2, 1] = u * d21 + d3w + nk * P[33]
        jr[2, 2] = u * d22
        jr[2, 3] = d3b
    return r0, r1, r2


@_jit
def f_cont(P, x, beta, xi, out, jr):
    """``x_dot = f(x, beta, xi)`` of eq. (19) into ``out`` (6,); ``jr`` (3, 4) scratch."""
    u = x[0]
    w = x[1]
    q = x[2]
    th = x[3]
    r0, r1, r2 = rhs(P, u, w, q, beta, jr, False)
    out[0] = P[1] * r0 + P[2] * r1 + P[3] * r2
    out[1] = P[4] * r0 + P[5] * r1 + P[6] * r2
    out[2] = P[7] * r0 + P[8] * r1 + P[9] * r2
    out[3] = q + x[5]
    out[4] = u * math.sin(th) - w * math.cos(th)
    out[5] = P[34] * x[5] + P[35] * xi
    return out


@_jit
def jac_cont(P, x, beta, A, B, jr):
    """Continuous Jacobians ``df/dx`` (6, 6) into ``A`` and ``df/dbeta`` (6,) into ``B``."""
    u = x[0]
    w = x[1]
    th = x[3]
    rhs(P, u, w, x[2], beta, jr, True)
    A[:, :] = 0.0
    for i in range(3):
        for j in range(3):
            A[i, j] = P[1 + 3 * i] * jr[0, j] + P[2 + 3 * i] * jr[1, j] + P[3 + 3 * i] * jr[2, j]
        B[i] = P[1 + 3 * i] * jr[0, 3] + P[2 + 3 * i] * jr[1, 3] + P[3 + 3 * i] * jr[2, 3]
    B[3] = 0.0
    B[4] = 0.0
    B[5] = 0.0
    A[3, 2] = 1.0
    A[3, 5] = 1.0
    st = math.sin(th)
    ct = math.cos(th)
    A[4, 0] = st
    A[4, 1] = -ct
    A[4, 3] = u * ct + w * st
    A[5, 5] = P[34]
    return A, B


@_jit
def euler_step(P, x, beta, h, out, jr):
    """``x + h f(x, beta, 0)`` (eqs. 20-21) into ``out`` (may not alias ``x``)."""
    f_cont(P, x, beta, 0.0, out, jr)
    for i in range(6):
        out[i] = x[i] + h * out[i]
    return out


@_jit
def euler_jac(P, x, beta, h, A, B, jr):
    """Jacobians of :func:`euler_step`: ``I + h df/dx`` and ``h df/dbeta``."""
    jac_cont(P, x, beta, A, B, jr)
    for i in range(6):
        for j in range(6):
            A[i, j] *= h
        A[i, i] += 1.0
        B[i] *= h
    return A, B


# -- plant: RK4 with the earth position and the floor angle ------------------------------------
@_jit
def floor_f(kind, fp, X, Xdot):
    """Floor term ``f = -theta*_dot`` of a profile floor at ``X`` (kind 1 sinusoid, 2 spline)."""
    if kind == 1:
        a = fp[0]
        kw = fp[1]
        h1 = a * kw * math.cos(kw * X)
        h2 = -a * kw * kw * math.sin(kw * X)
    else:
        h1, h2 = spline_d12(fp, X)
    return -h2 * Xdot / (1.0 + h1 * h1)


@_jit
def spline_d12(fp, X):
    """First and second derivative of a piecewise cubic packed as
    ``[n, x_0..x_n, c3_0..c3_{n-1}, c2.., c1.., c0..]``; linear beyond the ends."""
    n = int(fp[0])
    x0 = fp[1]
    xn = fp[1 + n]
    c3 = 2 + n
    c2 = c3 + n
    c1 = c2 + n
    if X <= x0:
        return fp[c1], 0.0
    if X >= xn:
        i = n - 1
        d = xn - fp[1 + i]
        return 3.0 * fp[c3 + i] * d * d + 2.0 * fp[c2 + i] * d + fp[c1 + i], 0.0
    lo = 0
    hi = n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if fp[1 + mid] <= X:
            lo = mid
        else:
            hi = mid
    d = X - fp[1 + lo]
    return (3.0 * fp[c3 + lo] * d * d + 2.0 * fp[c2 + lo] * d + fp[c1 + lo],
            6.0 * fp[c3 + lo] * d + 2.0 * fp[c2 + lo])


@_jit
def plant_deriv(P, z, beta, xi, kind, fp, xv, fv, out, jr):
    for i in range(6):
        xv[i] = z[i]
    u = xv[0]
    w = xv[1]
    thc = xv[3] + z[8]
    cth = math.cos(thc)
    sth = math.sin(thc)
    Xdot = u * cth + w * sth
    if kind != 0:
        xv[5] = floor_f(kind, fp, z[6], Xdot)
    f_cont(P, xv, beta, xi, fv, jr)
    for i in range(6):
        out[i] = fv[i]
    if kind != 0:
        out[5] = 0.0  # x_f is algebraic for a profile floor
    out[6] = Xdot
    out[7] = u * sth - w * cth
    out[8] = -xv[5]


@_jit
def plant_step(P, z, beta, xi, dt, substeps, kind, fp, work, jr):
    """Advance the plant state ``z`` (9,) in place by ``dt`` with ``substeps`` RK4 steps.
    ``work`` (7, 9) and ``jr`` (3, 4) are scratch arrays."""
    h = dt / substeps
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    xv = work[5, :6]
    fv = work[6, :6]
    for _ in range(substeps):
        plant_deriv(P, z, beta, xi, kind, fp, xv, fv, k1, jr)
        for i in range(9):
            tmp[i] = z[i] + 0.5 * h * k1[i]
        plant_deriv(P, tmp, beta, xi, kind, fp, xv, fv, k2, jr)
        for i in range(9):
            tmp[i] = z[i] + 0.5 * h * k2[i]
        plant_deriv(P, tmp, beta, xi, kind, fp, xv, fv, k3, jr)
        for i in range(9):
            tmp[i] = z[i] + h * k3[i]
        plant_deriv(P, tmp, beta, xi, kind, fp, xv, fv, k4, jr)
        for i in range(9):
            z[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    if kind != 0:
        thc = z[3] + z[8]
        z[5] = floor_f(kind, fp, z[6], z[0] * math.cos(thc) + z[1] * math.sin(thc))
    return z


# -- MPC: internal models and the condensed QP --------------------------------------------------
@_jit
def euler_step_jac(P, x, beta, h, out, A, B, jr):
    """:func:`euler_step` and :func:`euler_jac` in one evaluation of the forces."""
    u = x[0]
    w = x[1]
    q = x[2]
    th = x[3]
    r0, r1, r2 = rhs(P, u, w, q, beta, jr, True)
    st = math.sin(th)
    ct = math.cos(th)
    f0 = P[1] * r0 + P[2] * r1 + P[3] * r2
    f1 = P[4] * r0 + P[5] * r1 + P[6] * r2
    f2 = P[7] * r0 + P[8] * r1 + P[9] * r2
    out[0] = u + h * f0
    out[1] = w + h * f1
    out[2] = q + h * f2
    out[3] = th + h * (q + x[5])
    out[4] = x[4] + h * (u * st - w * ct)
    out[5] = x[5] + h * (P[34] * x[5])
    A[:, :] = 0.0
    for i in range(3):
        for j in range(3):
            A[i, j] = h * (P[1 + 3 * i] * jr[0, j] + P[2 + 3 * i] * jr[1, j] + P[3 + 3 * i] * jr[2, j])
        B[i] = h * (P[1 + 3 * i] * jr[0, 3] + P[2 + 3 * i] * jr[1, 3] + P[3 + 3 * i] * jr[2, 3])
    B[3] = 0.0
    B[4] = 0.0
    B[5] = 0.0
    A[3, 2] = h
    A[3, 5] = h
    A[4, 0] = h * st
    A[4, 1] = -h * ct
    A[4, 3] = h * (u * ct + w * st)
    A[5, 5] = h * P[34]
    for i in range(6):
        A[i, i] += 1.0


@_jit
def shift_tail(plan, bnom):
    """``bnom = {plan_2, ..., plan_N, 0}``: the shifted tail of algorithm 4.1, step 2."""
    N = plan.shape[0]
    for i in range(N - 1):
        bnom[i] = plan[i + 1]
    bnom[N - 1] = 0.0


@_jit
def linearise_ltv(P, x0, bnom, h, xnom, A, B, jr):
    """Steps 2-3 of algorithm 4.1: roll the Euler model out from ``x0`` along ``bnom`` and
    take the Jacobians (27) at every point. Returns False if the rollout is not finite."""
    N = bnom.shape[0]
    for i in range(6):
        xnom[0, i] = x0[i]
    ok = True
    for i in range(N):
        euler_step_jac(P, xnom[i], bnom[i], h, xnom[i + 1], A[i], B[i], jr)
        for j in range(6):
            if not math.isfinite(xnom[i + 1, j]):
                ok = False
    return ok


@_jit
def linearise_lti(A0, x_trim, x0, xnom, dx, tmp):
    """The free response of eq. (25) from ``x0``. Returns False if it is not finite."""
    N = xnom.shape[0] - 1
    for i in range(6):
        xnom[0, i] = x0[i]
        dx[i] = x0[i] - x_trim[i]
    ok = True
    for k in range(N):
        for i in range(6):
            s = 0.0
            for j in range(6):
                s += A0[i, j] * dx[j]
            tmp[i] = s
        for i in range(6):
            dx[i] = tmp[i]
            xnom[k + 1, i] = x_trim[i] + dx[i]
            if not math.isfinite(xnom[k + 1, i]):
                ok = False
    return ok


@_jit
def build_gamma(A, B, G):
    """Sensitivities ``Gamma_i = A_i Gamma_{i-1} + B_i e_i^T`` into ``G`` (N, 6, N), using the
    sparsity of the vehicle's Jacobian (rows u, w, q depend on u, w, q only; theta on q and
    x_f; kappa on u, w, theta, kappa; x_f on x_f; B has no x_f entry, so x_f stays 0)."""
    N = B.shape[0]
    for i in range(N):
        for r in range(6):
            for j in range(i, N):
                G[i, r, j] = 0.0
    for r in range(6):
        G[0, r, 0] = B[0, r]
    for i in range(1, N):
        a = A[i]
        for j in range(i):
            g0 = G[i - 1, 0, j]
            g1 = G[i - 1, 1, j]
            g2 = G[i - 1, 2, j]
            g3 = G[i - 1, 3, j]
            g4 = G[i - 1, 4, j]
            g5 = G[i - 1, 5, j]
            G[i, 0, j] = a[0, 0] * g0 + a[0, 1] * g1 + a[0, 2] * g2
            G[i, 1, j] = a[1, 0] * g0 + a[1, 1] * g1 + a[1, 2] * g2
            G[i, 2, j] = a[2, 0] * g0 + a[2, 1] * g1 + a[2, 2] * g2
            G[i, 3, j] = a[3, 2] * g2 + a[3, 3] * g3 + a[3, 5] * g5
            G[i, 4, j] = a[4, 0] * g0 + a[4, 1] * g1 + a[4, 3] * g3 + a[4, 4] * g4
            G[i, 5, j] = a[5, 5] * g5
        for r in range(6):
            G[i, r, i] = B[i, r]


@_jit
def build_qp(A, B, G, HGG, xnom, bnom, ltv, Rc, Pc, beta_max, H, c, xl, xu, write_H):
    """The condensed QP of one step (``1/2 z'Hz + c'z``, ``xl <= z <= xu`` on the moves):
    for LTV the sensitivities and ``HGG = Gamma'QGamma`` are rebuilt first (for LTI they are
    fixed). ``H[:N, :N] = HGG + Pc I`` is written when ``write_H``; ``c = Gamma'Q xnom + Pc beta*``
    (LTV) and the bounds on ``z = beta - beta*`` (LTV) or ``z = beta`` (LTI)."""
    N = B.shape[0]
    ith = 3
    ik = 4
    if ltv:
        build_gamma(A, B, G)
        for a in range(N):
            for b in range(N):
                HGG[a, b] = 0.0
        for i in range(N):
            for a in range(i + 1):
                ka = G[i, ik, a]
                ta = Rc * G[i, ith, a]
                for b in range(a, i + 1):
                    HGG[a, b] += ka * G[i, ik, b] + ta * G[i, ith, b]
        for a in range(N):
            for b in range(a):
                HGG[a, b] = HGG[b, a]
    if write_H:
        for b in range(N):
            for a in range(N):
                H[a, b] = HGG[a, b]
            H[b, b] += Pc
    for a in range(N):
        c[a] = 0.0
    for i in range(N):
        xk = xnom[i + 1, ik]
        xt = Rc * xnom[i + 1, ith]
        for a in range(i + 1):
            c[a] += G[i, ik, a] * xk + G[i, ith, a] * xt
    for a in range(N):
        if ltv:
            c[a] += Pc * bnom[a]
            xl[a] = -beta_max - bnom[a]
            xu[a] = beta_max - bnom[a]
        else:
            xl[a] = -beta_max
            xu[a] = beta_max


@_jit
def apply_plan(base, z, plan, beta_max):
    """``plan = clip(base + z[:N], -beta_max, beta_max)``; returns the first move."""
    N = plan.shape[0]
    for i in range(N):
        v = base[i] + z[i]
        plan[i] = -beta_max if v < -beta_max else (beta_max if v > beta_max else v)
    return plan[0]


# -- Kalman filter algebra ----------------------------------------------------------------------
@_jit
def ekf_predict_vehicle(P, x, beta, h, Pm, Qn, A, B, xp, tmp, jr):
    """EKF time update on the vehicle's Euler model in one pass: ``x <- F(x, beta)``,
    ``Pm <- A Pm A' + Qn`` with ``A`` the Jacobian at the old ``x``."""
    euler_step_jac(P, x, beta, h, xp, A, B, jr)
    for i in range(6):
        x[i] = xp[i]
    cov_predict(A, Pm, Qn, tmp)


@_jit
def sandwich(A, Pm, tmp):
    """``Pm <- A Pm A'`` in place, symmetric by construction (``tmp`` (n, n) scratch)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            s = 0.0
            for t in range(n):
                s += A[i, t] * Pm[t, j]
            tmp[i, j] = s
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for t in range(n):
                s += tmp[i, t] * A[j, t]
            Pm[i, j] = s
            Pm[j, i] = s


@_jit
def cov_predict(A, Pm, Qn, tmp):
    """``Pm <- A Pm A' + Qn`` in place (``tmp`` (n, n) scratch)."""
    sandwich(A, Pm, tmp)
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            Pm[i, j] += Qn[i, j]


@_jit
def kf_update(x, Pm, H, R, y, innov, PHt, S, K, IKH, tmp, gate):
    """Measurement update in Joseph form; ``S`` is solved by Cholesky.
    Scratch: PHt (n, m), S (m, m), K (n, m), IKH (n, n), tmp (n, n).
    Returns 0 applied; 1 rejected by the innovation gate (normalised innovation squared
    above ``gate``; ``gate <= 0``: no gate); 2 a measurement is not finite; 3 S is not
    positive definite. Nothing is changed unless 0."""
    n = x.shape[0]
    m = y.shape[0]
    for i in range(m):
        if not math.isfinite(y[i]):
            return 2
        s = 0.0
        for j in range(n):
            s += H[i, j] * x[j]
        innov[i] = y[i] - s
    for i in range(n):
        for a in range(m):
            s = 0.0
            for t in range(n):
                s += Pm[i, t] * H[a, t]
            PHt[i, a] = s
    for a in range(m):
        for b in range(m):
            s = R[a, b]
            for t in range(n):
                s += H[a, t] * PHt[t, b]
            S[a, b] = s
    # Cholesky S = L L' in place (lower)
    for j in range(m):
        d = S[j, j]
        for t in range(j):
            d -= S[j, t] * S[j, t]
        if not d > 0.0:
            return 3
        d = math.sqrt(d)
        S[j, j] = d
        for i in range(j + 1, m):
            s = S[i, j]
            for t in range(j):
                s -= S[i, t] * S[j, t]
            S[i, j] = s / d
    # normalised innovation squared: |L^-1 innov|^2
    nis = 0.0
    for a in range(m):
        s = innov[a]
        for t in range(a):
            s -= S[a, t] * K[0, t]
        K[0, a] = s / S[a, a]
        nis += K[0, a] * K[0, a]
    if gate > 0.0 and not nis <= gate:
        return 1
    # K = PHt S^-1: solve K L L' = PHt row by row
    for i in range(n):
        for a in range(m):  # forward: z L' ... solve (L L') k = PHt[i]
            s = PHt[i, a]
            for t in range(a):
                s -= S[a, t] * K[i, t]
            K[i, a] = s / S[a, a]
        for a in range(m - 1, -1, -1):
            s = K[i, a]
            for t in range(a + 1, m):
                s -= S[t, a] * K[i, t]
            K[i, a] = s / S[a, a]
    for i in range(n):
        s = 0.0
        for a in range(m):
            s += K[i, a] * innov[a]
        x[i] += s
    for i in range(n):
        for j in range(n):
            s = 1.0 if i == j else 0.0
            for a in range(m):
                s -= K[i, a] * H[a, j]
            IKH[i, j] = s
    sandwich(IKH, Pm, tmp)
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for a in range(m):
                for b in range(m):
                    s += K[i, a] * R[a, b] * K[j, b]
            Pm[i, j] += s
            if j != i:
                Pm[j, i] += s
    return 0


@_jit
def is_spd(Pm, L):
    """True if ``Pm`` is finite, symmetric and positive definite (Cholesky into scratch ``L``)."""
    n = Pm.shape[0]
    for i in range(n):
        for j in range(n):
            if not math.isfinite(Pm[i, j]) or abs(Pm[i, j] - Pm[j, i]) > 1e-9 * (abs(Pm[i, j]) + 1e-300):
                return False
    for j in range(n):
        d = Pm[j, j]
        for t in range(j):
            d -= L[j, t] * L[j, t]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            s = Pm[i, j]
            for t in range(j):
                s -= L[i, t] * L[j, t]
            L[i, j] = s / d
    return True
