"""The Kalman filter's algebra: covariance time update, Joseph-form measurement update with
an innovation gate, and the positive-definiteness check. Compiled kernels (:mod:`auvsim.core.jit`)
on preallocated arrays; nothing is allocated per call."""

from __future__ import annotations

import math

from ..core.jit import kernel

# kf_update's outcomes
APPLIED, GATED, NOT_FINITE, S_NOT_PD = 0, 1, 2, 3


@kernel(inline=True)
def matmul(X, Y, out, transpose_y):
    """``out = X Y`` (or ``X Y'`` if ``transpose_y``), sums taken in index order."""
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            s = 0.0
            for t in range(X.shape[1]):
                s += X[i, t] * (Y[j, t] if transpose_y else Y[t, j])
            out[i, j] = s


@kernel(inline=True)
def cholesky(A, L):
    """Lower Cholesky factor of ``A`` (n, n) into ``L`` (may be ``A`` itself: in place); only
    the lower triangle of ``L`` is written. Returns False if ``A`` is not positive definite."""
    n = A.shape[0]
    for j in range(n):
        d = A[j, j]
        for t in range(j):
            d -= L[j, t] * L[j, t]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for t in range(j):
                s -= L[i, t] * L[j, t]
            L[i, j] = s / d
    return True


@kernel(inline=True)
def sandwich(A, Pm, tmp):
    """``Pm <- A Pm A'`` in place, symmetric by construction (``tmp`` (n, n) scratch)."""
    n = A.shape[0]
    matmul(A, Pm, tmp, False)
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for t in range(n):
                s += tmp[i, t] * A[j, t]
            Pm[i, j] = s
            Pm[j, i] = s


@kernel(inline=True)
def cov_predict(A, Pm, Qn, tmp):
    """``Pm <- A Pm A' + Qn`` in place (``tmp`` (n, n) scratch)."""
    sandwich(A, Pm, tmp)
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            Pm[i, j] += Qn[i, j]


@kernel
def kf_update(x, Pm, H, R, y, innov, PHt, S, K, IKH, tmp, gate, nis_out):
    """Measurement update in Joseph form; ``S`` is solved by Cholesky.
    Scratch: PHt (n, m), S (m, m), K (n, m), IKH (n, n), tmp (n, n); ``nis_out[0]`` receives the
    normalised innovation squared (NaN if it could not be computed).
    Returns APPLIED; GATED, rejected by the innovation gate (normalised innovation squared
    above ``gate``; ``gate <= 0``: no gate); NOT_FINITE, a measurement is not finite; S_NOT_PD,
    S is not positive definite. Nothing is changed unless APPLIED."""
    n = x.shape[0]
    m = y.shape[0]
    nis_out[0] = math.nan
    for i in range(m):
        if not math.isfinite(y[i]):
            return NOT_FINITE
        s = 0.0
        for j in range(n):
            s += H[i, j] * x[j]
        innov[i] = y[i] - s
    matmul(Pm, H, PHt, True)
    for a in range(m):
        for b in range(m):
            s = R[a, b]
            for t in range(n):
                s += H[a, t] * PHt[t, b]
            S[a, b] = s
    if not cholesky(S, S):  # S = L L' in place (lower)
        return S_NOT_PD
    # normalised innovation squared: |L^-1 innov|^2
    nis = 0.0
    for a in range(m):
        s = innov[a]
        for t in range(a):
            s -= S[a, t] * K[0, t]
        K[0, a] = s / S[a, a]
        nis += K[0, a] * K[0, a]
    nis_out[0] = nis
    if gate > 0.0 and not nis <= gate:
        return GATED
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
    return APPLIED


@kernel
def is_spd(Pm, L):
    """True if ``Pm`` is finite, symmetric and positive definite (Cholesky into scratch ``L``)."""
    n = Pm.shape[0]
    for i in range(n):
        for j in range(n):
            if not math.isfinite(Pm[i, j]) or abs(Pm[i, j] - Pm[j, i]) > 1e-9 * (abs(Pm[i, j]) + 1e-300):
                return False
    return cholesky(Pm, L)


@kernel
def nees(e, cov, L, z):
    """Normalised estimation error squared ``e' cov^-1 e`` by Cholesky (``L`` (n, n) and ``z`` (n,)
    scratch); NaN if ``cov`` is not positive definite."""
    if not cholesky(cov, L):
        return math.nan
    n = e.shape[0]
    out = 0.0
    for i in range(n):
        s = e[i]
        for t in range(i):
            s -= L[i, t] * z[t]
        z[i] = s / L[i, i]
        out += z[i] * z[i]
    return out


@kernel
def nees_block(e, cov, idx, eb, cb, L, z):
    """:func:`nees` of the states ``idx`` alone: ``e_s' C_ss^-1 e_s`` with ``C_ss`` their full
    covariance block (into ``cb`` (m, m)), ``e_s`` into ``eb`` (m,); ``L`` (m, m), ``z`` (m,)
    scratch; NaN if there are none or the block is not positive definite."""
    m = idx.shape[0]
    if m == 0:
        return math.nan
    for a in range(m):
        eb[a] = e[idx[a]]
        for b in range(m):
            cb[a, b] = cov[idx[a], idx[b]]
    return nees(eb, cb, L, z)
