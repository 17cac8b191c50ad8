"""The condensed QP of one step (eqs. 25-28, algorithm 4.1 steps 2-4), as compiled kernels.

The predicted states are ``x_{i+1} = xnom_{i+1} + Gamma_i z`` (``i = 0 .. N-1``), with
``xnom`` the internal model's response to the linearisation point ``beta*`` and
``Gamma`` the sensitivities of the forward recursion
``Gamma_i = A_i Gamma_{i-1} + B_i e_i^T``. The cost of :mod:`auvsim.mpc.cost` with
diagonal Q on the states ``qidx`` (weights ``qw``) becomes ``1/2 z'Hz + c'z``.
"""

from __future__ import annotations

import math

from ..core.fnptr import call
from ..core.jit import kernel, slot_index, unsigned, view1, view2, view2f, view3
from ..vehicle.codegen import K_EULER, K_GAMMA
from ..vehicle.state import IK, ITH, NX


@kernel(inline=True)
def shift_tail(plan, bnom):
    """``bnom = {plan_2, ..., plan_N, 0}``: the shifted tail of algorithm 4.1, step 2."""
    N = plan.shape[0]
    for i in range(N - 1):
        bnom[i] = plan[i + 1]
    bnom[N - 1] = 0.0


@kernel
def linearise_ltv(vm, x0, bnom, h, xnom, A, B):
    """Steps 2-3 of algorithm 4.1: roll the Euler model of the vehicle ``vm = (P, fns)`` (its
    generated ``euler`` kernel) out from ``x0`` along ``bnom`` and take the Jacobians (27) at
    every point. Returns False if the rollout is not finite."""
    P, fns = vm
    N = bnom.shape[0]
    n = x0.shape[0]
    for i in range(n):
        xnom[0, i] = x0[i]
    ok = True
    for i in range(N):
        call(fns[K_EULER], (P, xnom[i], bnom[i], h, xnom[i + 1], A[i], B[i]))
        for j in range(n):
            if not math.isfinite(xnom[i + 1, j]):
                ok = False
    return ok


@kernel(inline=True)
def _free_response(A0, x_trim, x0, xnom, dx, tmp, n):
    """:func:`linearise_lti` for ``n`` states (inlined: a constant ``n`` lets the compiler unroll)."""
    N = xnom.shape[0] - 1
    for i in range(n):
        xnom[0, i] = x0[i]
        dx[i] = x0[i] - x_trim[i]
    ok = True
    for k in range(N):
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += A0[i, j] * dx[j]
            tmp[i] = s
        for i in range(n):
            dx[i] = tmp[i]
            xnom[k + 1, i] = x_trim[i] + dx[i]
            if not math.isfinite(xnom[k + 1, i]):
                ok = False
    return ok


@kernel
def linearise_lti(A0, x_trim, x0, xnom, dx, tmp):
    """The free response of eq. (25) from ``x0``. Returns False if it is not finite. The paper's
    six states (the default vehicle) take a copy with the size a constant (measured: a runtime
    size made the call 0.5 us slower, 1.4 -> 1.9 us); any other model's size is read from ``x0``."""
    if x0.shape[0] == NX:
        return _free_response(A0, x_trim, x0, xnom, dx, tmp, NX)
    return _free_response(A0, x_trim, x0, xnom, dx, tmp, x0.shape[0])


@kernel(inline=True)
def gamma_start(B, G, zero):
    """If ``zero``, zero the entries of ``G`` (N, n, N) the recursion does not write (moves
    after stage i: they stay zero from one call to the next); set ``Gamma_0 = B_0 e_0^T``;
    returns N."""
    N = B.shape[0]
    n = B.shape[1]
    if zero:
        for i in range(N):
            for r in range(n):
                for j in range(i, N):
                    G[i, r, j] = 0.0
    for r in range(n):
        G[0, r, 0] = B[0, r]
    return N


@kernel
def build_gamma(vm, A, B, G, zero=True):
    """Sensitivities ``Gamma_i = A_i Gamma_{i-1} + B_i e_i^T`` into ``G`` (N, n, N): ``Gamma_0``
    here, the rest by the vehicle model's generated ``gamma`` kernel (``vm = (P, fns)``), unrolled
    over its Euler Jacobian's structure (:mod:`auvsim.vehicle.codegen`). ``zero`` False: the entries
    above the recursion's (``G[i, :, j]``, j > i) are zero already (a ``G`` this filled before)."""
    N = gamma_start(B, G, zero)
    call(vm[1][K_GAMMA], (A, B, G, N))


@kernel(inline=True)
def _hgg_two(G, q0, q1, w0, w1, S, N):
    """``S += sum_i Gamma_i' Q Gamma_i`` (upper triangle) for Q on the two states ``q0``, ``q1``
    (weights ``w0``, ``w1``): the weighted sensitivities hoisted out of the inner loop, which is
    elementwise in b (vectorised, unsigned index), and two stages per pass over a row (half the
    loads and stores of ``S``). Each entry still adds stage i's term, then stage i+1's, in that
    order: the same sums as one stage per pass, bit for bit (tests/test_golden.py).

    A row's loop starts at its column rounded down to a multiple of 8 and runs to the pass's last
    stage, so that it is whole vectors (8 doubles with AVX-512) with no scalar remainder at its
    start (measured: 2.12 -> 1.92 us at N = 30). What that adds is harmless: below the diagonal it
    writes values :func:`build_qp` overwrites with the mirror of the upper triangle, and to an
    entry whose stage has not begun (column b > stage i, where ``G[i, :, b]`` is zero) it adds an
    exact zero, which leaves the sum's bits as they are."""
    i = 0
    while i + 1 < N:
        g0, g1, f0, f1 = G[i, q0], G[i, q1], G[i + 1, q0], G[i + 1, q1]
        for a in range(i + 2):
            ka, ta, kb, tb = w0 * g0[a], w1 * g1[a], w0 * f0[a], w1 * f1[a]
            h = S[a]
            for b in range((a // 8) * 8, i + 2):
                ub = unsigned(b)
                t = h[ub] + (ka * g0[ub] + ta * g1[ub])
                h[ub] = t + (kb * f0[ub] + tb * f1[ub])
        i += 2
    if i < N:  # an odd horizon's last stage
        g0, g1 = G[i, q0], G[i, q1]
        for a in range(i + 1):
            ka, ta = w0 * g0[a], w1 * g1[a]
            h = S[a]
            for b in range((a // 8) * 8, i + 1):
                ub = unsigned(b)
                h[ub] += ka * g0[ub] + ta * g1[ub]


@kernel
def build_qp(vm, A, B, G, HGG, xnom, bnom, ltv, qidx, qw, Pc, beta_max, H, c, xl, xu, write_H):
    """The condensed QP of one step (``1/2 z'Hz + c'z``, ``xl <= z <= xu`` on the moves):
    for LTV the sensitivities and ``HGG = Gamma'QGamma`` are rebuilt first (for LTI they are
    fixed). ``H[:N, :N] = HGG + Pc I`` is written when ``write_H``; ``c = Gamma'Q xnom + Pc beta*``
    (LTV) and the bounds on ``z = beta - beta*`` (LTV) or ``z = beta`` (LTI). Q is diagonal
    with weights ``qw`` on the states ``qidx``. ``G`` is zero above the recursion's entries
    (zeroed once; the recursion never writes there). For LTV with ``write_H``, Gamma'QGamma is
    summed in ``H[:N, :N]`` itself (its transpose, which is C-ordered; the matrix is symmetric)
    and ``HGG`` is not used: the same sums in the same order, without the copy."""
    N = B.shape[0]
    nq = qidx.shape[0]
    if ltv:
        build_gamma(vm, A, B, G, False)
        S = H.T if write_H else HGG  # both C-ordered
        for a in range(N):
            for b in range(N):
                S[a, b] = 0.0
        if nq == 2:  # the paper's Q (kappa, theta)
            _hgg_two(G, qidx[0], qidx[1], qw[0], qw[1], S, N)
        else:
            for i in range(N):
                for a in range(i + 1):
                    for b in range(a, i + 1):
                        s = (qw[0] * G[i, qidx[0], a]) * G[i, qidx[0], b]
                        for t in range(1, nq):
                            s += (qw[t] * G[i, qidx[t], a]) * G[i, qidx[t], b]
                        S[a, b] += s
        for a in range(N):
            for b in range(a):
                S[a, b] = S[b, a]
    if write_H:
        if ltv:
            for b in range(N):
                H[b, b] += Pc
        else:
            for b in range(N):
                for a in range(N):
                    H[a, b] = HGG[a, b]
                H[b, b] += Pc
    for a in range(N):
        c[a] = 0.0
    for i in range(N):
        x0 = qw[0] * xnom[i + 1, qidx[0]]
        x1 = qw[1] * xnom[i + 1, qidx[1]] if nq > 1 else 0.0
        if nq == 2:  # the paper's Q: elementwise in a, vectorised (unsigned index)
            g0 = G[i, qidx[0]]
            g1 = G[i, qidx[1]]
            for a in range(i + 1):
                ua = unsigned(a)
                c[ua] += g0[ua] * x0 + g1[ua] * x1
            continue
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


@kernel(inline=True)
def apply_plan(base, z, plan, beta_max):
    """``plan = clip(base + z[:N], -beta_max, beta_max)``; returns the first move."""
    N = plan.shape[0]
    for i in range(N):
        v = base[i] + z[i]
        plan[i] = -beta_max if v < -beta_max else (beta_max if v > beta_max else v)
    return plan[0]


@kernel
def qp_options(
    H, c, xl, xu, G, hl, hu, xnom, Gam, base, u_prev, write_H, wd, wdDtD, trust, pitch_max, kappa_min, rate, rate_row
):
    """The terms of the QP beyond the paper's, after :func:`build_qp` (each off when its
    parameter is 0 or NaN): the input-rate weight ``wd |D beta - e_0 u_prev|^2`` (``wdDtD =
    wd D'D``) with ``beta = base + z``; the trust region ``|z| <= trust``; the softened state
    bounds ``theta <= pitch_max + s``, ``theta >= -pitch_max - s`` and ``kappa >= kappa_min - s``
    (rows of ``G`` from 0, slacks after the N moves); the rate bound ``|D beta - e_0 u_prev| <=
    rate`` (rows from ``rate_row``)."""
    N = base.shape[0]
    if wd != 0.0:
        if write_H:
            for a in range(N):
                for b in range(N):
                    H[a, b] += wdDtD[a, b]
        for a in range(N):
            s = 0.0
            for b in range(N):
                s += wdDtD[a, b] * base[b]
            c[a] += s
        c[0] -= wd * u_prev
    if not math.isnan(trust):
        for a in range(N):
            if xl[a] < -trust:
                xl[a] = -trust
            if xu[a] > trust:
                xu[a] = trust
    r, j = 0, N
    if not math.isnan(pitch_max):
        for sign in (-1.0, 1.0):
            for i in range(N):
                for a in range(N):
                    G[r + i, a] = Gam[i, ITH, a]
                G[r + i, j] = sign
                if sign < 0.0:
                    hu[r + i] = pitch_max - xnom[i + 1, ITH]
                else:
                    hl[r + i] = -pitch_max - xnom[i + 1, ITH]
            r += N
        j += 1
    if not math.isnan(kappa_min):
        for i in range(N):
            for a in range(N):
                G[r + i, a] = Gam[i, IK, a]
            G[r + i, j] = 1.0
            hl[r + i] = kappa_min - xnom[i + 1, IK]
    if not math.isnan(rate):
        r0 = rate_row
        hl[r0] = base[0] - u_prev
        for i in range(1, N):
            hl[r0 + i] = base[i] - base[i - 1]
        for i in range(N):
            hu[r0 + i] = rate - hl[r0 + i]
            hl[r0 + i] = -rate - hl[r0 + i]


@kernel
def input_weight(state_dependent, Pc, a, b, kappa_hat):
    """P_c of eq. (30): ``a kappa_hat^2 + b`` if ``state_dependent``, else the constant ``Pc``."""
    if state_dependent:
        return a * kappa_hat * kappa_hat + b
    return Pc


# -- one step on the arenas of the controller and of its QP (auvsim.core.jit.Arena) ------------------
# the controller's arrays, in the order of its slot table, and its parameter vector ``prm``
MPC_SLOTS = (
    "plan",
    "tail",
    "bnom",
    "xnom",
    "A",
    "B",
    "Gam",
    "HGG",
    "dx",
    "dx2",
    "x_trim",
    "wdDtD",
    "zeros",
    "qw",
    "prm",
)
MS = slot_index("MpcSlot", MPC_SLOTS)
PRM = (
    "ltv",
    "free_response",
    "state_dependent",
    "Pc",
    "a",
    "b",
    "beta_max",
    "wd",
    "trust",
    "pitch_max",
    "kappa_min",
    "rate",
    "rate_row",
    "dt",
    "j_pitch",
    "j_kappa",
)  # NaN: option off; j_*: slack index or -1
PR = slot_index("MpcParameter", PRM)
QP_SLOTS = ("H", "c", "G", "h_l", "h_u", "x_l", "x_u", "solution")
QS = slot_index("QpSlot", QP_SLOTS)


@kernel
def mpc_prepare(mb, ms):
    """Step 2 of algorithm 4.1: the shifted tail of the last plan and (LTV) the linearisation
    point (the tail, or 0 about the free response)."""
    prm = view1(mb, ms, MS.prm)
    tail = view1(mb, ms, MS.tail)
    bnom = view1(mb, ms, MS.bnom)
    shift_tail(view1(mb, ms, MS.plan), tail)
    if prm[PR.ltv] != 0.0:
        for i in range(bnom.shape[0]):
            bnom[i] = 0.0 if prm[PR.free_response] != 0.0 else tail[i]


@kernel
def mpc_linearise(vm, x_hat, mb, ms):
    """:func:`linearise_ltv` (LTV) or :func:`linearise_lti` (LTI) from ``x_hat``; False if the
    prediction is not finite."""
    prm = view1(mb, ms, MS.prm)
    xnom = view2(mb, ms, MS.xnom)
    A = view3(mb, ms, MS.A)
    if prm[PR.ltv] != 0.0:
        return linearise_ltv(vm, x_hat, view1(mb, ms, MS.bnom), prm[PR.dt], xnom, A, view2(mb, ms, MS.B))
    return linearise_lti(A[0], view1(mb, ms, MS.x_trim), x_hat, xnom, view1(mb, ms, MS.dx), view1(mb, ms, MS.dx2))


@kernel
def mpc_build(vm, x_hat, mb, ms, qb, qs, qidx, u_prev, write_H):
    """The QP of the step into the QP's arena: :func:`build_qp` with the input weight of
    ``x_hat``, then :func:`qp_options`; returns P_c."""
    prm = view1(mb, ms, MS.prm)
    ltv = prm[PR.ltv] != 0.0
    Pc = input_weight(prm[PR.state_dependent] != 0.0, prm[PR.Pc], prm[PR.a], prm[PR.b], x_hat[IK])
    A, B, G = view3(mb, ms, MS.A), view2(mb, ms, MS.B), view3(mb, ms, MS.Gam)
    xnom, bnom = view2(mb, ms, MS.xnom), view1(mb, ms, MS.bnom)
    H, c, xl, xu = view2f(qb, qs, QS.H), view1(qb, qs, QS.c), view1(qb, qs, QS.x_l), view1(qb, qs, QS.x_u)
    build_qp(
        vm,
        A,
        B,
        G,
        view2(mb, ms, MS.HGG),
        xnom,
        bnom,
        ltv,
        qidx,
        view1(mb, ms, MS.qw),
        Pc,
        prm[PR.beta_max],
        H,
        c,
        xl,
        xu,
        write_H,
    )
    qp_options(
        H,
        c,
        xl,
        xu,
        view2f(qb, qs, QS.G),
        view1(qb, qs, QS.h_l),
        view1(qb, qs, QS.h_u),
        xnom,
        G,
        bnom if ltv else view1(mb, ms, MS.zeros),
        u_prev,
        write_H,
        prm[PR.wd],
        view2(mb, ms, MS.wdDtD),
        prm[PR.trust],
        prm[PR.pitch_max],
        prm[PR.kappa_min],
        prm[PR.rate],
        int(prm[PR.rate_row]),
    )
    return Pc


@kernel
def mpc_finish(mb, ms, qb, qs, out):
    """After a solved QP: the plan (:func:`apply_plan` about the linearisation point, LTV, or 0)
    and its first move ``out[0]``; the slacks ``out[1]`` (pitch), ``out[2]`` (altitude), 0 if
    that bound is off."""
    prm = view1(mb, ms, MS.prm)
    sol = view1(qb, qs, QS.solution)
    base = view1(mb, ms, MS.bnom) if prm[PR.ltv] != 0.0 else view1(mb, ms, MS.zeros)
    out[0] = apply_plan(base, sol, view1(mb, ms, MS.plan), prm[PR.beta_max])
    for k in range(2):
        j = int(prm[PR.j_pitch + k])
        v = sol[j] if j >= 0 else 0.0
        out[1 + k] = v if v > 0.0 else 0.0
