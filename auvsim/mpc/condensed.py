"""The condensed QP of one step (eqs. 25-28, algorithm 4.1 steps 2-4), as compiled kernels.

The predicted states are ``x_{i+1} = xnom_{i+1} + Gamma_i z`` (``i = 0 .. N-1``), with
``xnom`` the internal model's response to the linearisation point ``beta*`` and
``Gamma`` the sensitivities of the forward recursion
``Gamma_i = A_i Gamma_{i-1} + B_i e_i^T``. The cost of :mod:`auvsim.mpc.cost` with
diagonal Q on the states ``qidx`` (weights ``qw``) becomes ``1/2 z'Hz + c'z``.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import kernel
from ..vehicle.equations import STEP_JACOBIAN_PATTERN, euler_step_jac
from ..vehicle.state import IK, IQ, ITH, IU, IW, IXF, NX

# the structure :func:`build_gamma_sparse` is written for: the vehicle's Euler-step Jacobian
SPARSE_PATTERN = STEP_JACOBIAN_PATTERN.copy()


@kernel
def shift_tail(plan, bnom):
    """``bnom = {plan_2, ..., plan_N, 0}``: the shifted tail of algorithm 4.1, step 2."""
    N = plan.shape[0]
    for i in range(N - 1):
        bnom[i] = plan[i + 1]
    bnom[N - 1] = 0.0


@kernel
def linearise_ltv(P, x0, bnom, h, xnom, A, B, jr):
    """Steps 2-3 of algorithm 4.1: roll the Euler model out from ``x0`` along ``bnom`` and
    take the Jacobians (27) at every point. Returns False if the rollout is not finite."""
    N = bnom.shape[0]
    for i in range(NX):
        xnom[0, i] = x0[i]
    ok = True
    for i in range(N):
        euler_step_jac(P, xnom[i], bnom[i], h, xnom[i + 1], A[i], B[i], jr)
        for j in range(NX):
            if not math.isfinite(xnom[i + 1, j]):
                ok = False
    return ok


@kernel
def linearise_lti(A0, x_trim, x0, xnom, dx, tmp):
    """The free response of eq. (25) from ``x0``. Returns False if it is not finite."""
    N = xnom.shape[0] - 1
    for i in range(NX):
        xnom[0, i] = x0[i]
        dx[i] = x0[i] - x_trim[i]
    ok = True
    for k in range(N):
        for i in range(NX):
            s = 0.0
            for j in range(NX):
                s += A0[i, j] * dx[j]
            tmp[i] = s
        for i in range(NX):
            dx[i] = tmp[i]
            xnom[k + 1, i] = x_trim[i] + dx[i]
            if not math.isfinite(xnom[k + 1, i]):
                ok = False
    return ok


@kernel
def gamma_start(B, G):
    """Zero the entries of ``G`` (N, n, N) the recursion does not write (moves after stage i)
    and set ``Gamma_0 = B_0 e_0^T``; returns N."""
    N = B.shape[0]
    n = B.shape[1]
    for i in range(N):
        for r in range(n):
            for j in range(i, N):
                G[i, r, j] = 0.0
    for r in range(n):
        G[0, r, 0] = B[0, r]
    return N


@kernel
def build_gamma_sparse(A, B, G):
    """Sensitivities ``Gamma_i = A_i Gamma_{i-1} + B_i e_i^T`` into ``G`` (N, 6, N) for Jacobians
    with the structure :data:`SPARSE_PATTERN` (the vehicle's Euler step); B has no x_f entry,
    so x_f stays 0. :func:`sensitivity_kernel` picks this or :func:`build_gamma_dense`."""
    N = gamma_start(B, G)
    for i in range(1, N):
        a = A[i]
        for j in range(i):
            gu = G[i - 1, IU, j]
            gw = G[i - 1, IW, j]
            gq = G[i - 1, IQ, j]
            gt = G[i - 1, ITH, j]
            gk = G[i - 1, IK, j]
            gf = G[i - 1, IXF, j]
            G[i, IU, j] = a[IU, IU] * gu + a[IU, IW] * gw + a[IU, IQ] * gq
            G[i, IW, j] = a[IW, IU] * gu + a[IW, IW] * gw + a[IW, IQ] * gq
            G[i, IQ, j] = a[IQ, IU] * gu + a[IQ, IW] * gw + a[IQ, IQ] * gq
            G[i, ITH, j] = a[ITH, IQ] * gq + a[ITH, ITH] * gt + a[ITH, IXF] * gf
            G[i, IK, j] = a[IK, IU] * gu + a[IK, IW] * gw + a[IK, ITH] * gt + a[IK, IK] * gk
            G[i, IXF, j] = a[IXF, IXF] * gf
        for r in range(NX):
            G[i, r, i] = B[i, r]


@kernel
def build_gamma_dense(A, B, G):
    """The same recursion as :func:`build_gamma_sparse` for Jacobians of any structure."""
    N = gamma_start(B, G)
    n = B.shape[1]
    for i in range(1, N):
        for j in range(i):
            for r in range(n):
                s = 0.0
                for t in range(n):
                    s += A[i, r, t] * G[i - 1, t, j]
                G[i, r, j] = s
        for r in range(n):
            G[i, r, i] = B[i, r]


def sensitivity_kernel(jacobian_at, states) -> tuple:
    """The Gamma recursion for an internal model: :func:`build_gamma_sparse` if the model's
    step Jacobians ``jacobian_at(x)`` (n, n) at every state of ``states`` vanish outside
    :data:`SPARSE_PATTERN`, else :func:`build_gamma_dense`. Returns ``(kernel, name)``."""
    for x in states:
        A = jacobian_at(x)
        if A.shape != SPARSE_PATTERN.shape or np.any(A[~SPARSE_PATTERN] != 0.0):
            return build_gamma_dense, "dense"
    return build_gamma_sparse, "sparse"


@kernel
def build_qp(A, B, G, HGG, xnom, bnom, ltv, sparse, qidx, qw, Pc, beta_max, H, c, xl, xu, write_H):
    """The condensed QP of one step (``1/2 z'Hz + c'z``, ``xl <= z <= xu`` on the moves):
    for LTV the sensitivities and ``HGG = Gamma'QGamma`` are rebuilt first (for LTI they are
    fixed). ``H[:N, :N] = HGG + Pc I`` is written when ``write_H``; ``c = Gamma'Q xnom + Pc beta*``
    (LTV) and the bounds on ``z = beta - beta*`` (LTV) or ``z = beta`` (LTI). Q is diagonal
    with weights ``qw`` on the states ``qidx``."""
    N = B.shape[0]
    nq = qidx.shape[0]
    if ltv:
        if sparse:
            build_gamma_sparse(A, B, G)
        else:
            build_gamma_dense(A, B, G)
        for a in range(N):
            for b in range(N):
                HGG[a, b] = 0.0
        if nq == 2:  # the paper's Q (kappa, theta): the weighted sensitivities hoisted out of the inner loop
            q0, q1, w0, w1 = qidx[0], qidx[1], qw[0], qw[1]
            for i in range(N):
                for a in range(i + 1):
                    ka = w0 * G[i, q0, a]
                    ta = w1 * G[i, q1, a]
                    for b in range(a, i + 1):
                        HGG[a, b] += ka * G[i, q0, b] + ta * G[i, q1, b]
        else:
            for i in range(N):
                for a in range(i + 1):
                    for b in range(a, i + 1):
                        s = (qw[0] * G[i, qidx[0], a]) * G[i, qidx[0], b]
                        for t in range(1, nq):
                            s += (qw[t] * G[i, qidx[t], a]) * G[i, qidx[t], b]
                        HGG[a, b] += s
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
        x0 = qw[0] * xnom[i + 1, qidx[0]]
        x1 = qw[1] * xnom[i + 1, qidx[1]] if nq > 1 else 0.0
        for a in range(i + 1):
            s = G[i, qidx[0], a] * x0
            if nq > 1:
                s += G[i, qidx[1], a] * x1
            for t in range(2, nq):
                s += G[i, qidx[t], a] * (qw[t] * xnom[i + 1, qidx[t]])
            c[a] += s
    for a in range(N):
        if ltv:
            c[a] += Pc * bnom[a]
            xl[a] = -beta_max - bnom[a]
            xu[a] = beta_max - bnom[a]
        else:
            xl[a] = -beta_max
            xu[a] = beta_max


@kernel
def apply_plan(base, z, plan, beta_max):
    """``plan = clip(base + z[:N], -beta_max, beta_max)``; returns the first move."""
    N = plan.shape[0]
    for i in range(N):
        v = base[i] + z[i]
        plan[i] = -beta_max if v < -beta_max else (beta_max if v > beta_max else v)
    return plan[0]
