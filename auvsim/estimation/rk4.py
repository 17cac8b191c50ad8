"""The EKF's model discretised like the plant: RK4 with the plant's sub-steps, and the exact
Jacobian of that step (``estimator.discretisation: rk4``).

Per sub-step of length ``h`` with ``k1 = f(x)``, ``k2 = f(x + h/2 k1)``, ``k3 = f(x + h/2 k2)``,
``k4 = f(x + h k3)`` (``beta`` held, ``xi = 0``) the step's Jacobian is
``I + h/6 (K1 + 2 K2 + 2 K3 + K4)`` with ``K1 = A(x)``, ``K2 = A(x + h/2 k1)(I + h/2 K1)``,
``K3 = A(x + h/2 k2)(I + h/2 K2)``, ``K4 = A(x + h k3)(I + h K3)``; the sub-steps' Jacobians
multiply. The paper's filter (eqs. 20-21, ``euler``) is :func:`auvsim.estimation.ekf.predict_vehicle`.
"""

from __future__ import annotations

from ..core.fnptr import call
from ..core.jit import kernel
from ..vehicle.codegen import K_STAGE
from .algebra import cov_predict, matmul


@kernel(inline=True)
def _stage(vm, x, beta, k, A):
    """``k = f(x, beta, 0)`` and ``A = df/dx`` at ``x``: the vehicle model's ``stage`` kernel."""
    P, fns = vm
    call(fns[K_STAGE], (P, x, beta, k, A))


@kernel
def rk4_step_jac(vm, x, beta, h, n, out, Phi, ks, Ks, xs, M, S):
    """``n`` RK4 sub-steps of length ``h`` from ``x`` into ``out`` and the Jacobian of the whole
    step into ``Phi`` (nx, nx) for the vehicle model ``vm = (P, fns)``. Scratch: ``ks`` (4, nx),
    ``Ks`` (4, nx, nx), ``xs`` (nx,), ``M``, ``S`` (nx, nx)."""
    NX = x.shape[0]
    for i in range(NX):
        out[i] = x[i]
        for j in range(NX):
            Phi[i, j] = 1.0 if i == j else 0.0
    for _ in range(n):
        for s in range(4):
            c = 0.0 if s == 0 else (h if s == 3 else 0.5 * h)
            for i in range(NX):
                xs[i] = out[i] + (c * ks[s - 1, i] if s > 0 else 0.0)
            _stage(vm, xs, beta, ks[s], M)  # M = A at the stage point
            if s == 0:
                for i in range(NX):
                    for j in range(NX):
                        Ks[0, i, j] = M[i, j]
            else:
                for i in range(NX):  # S = I + c K_{s-1}
                    for j in range(NX):
                        S[i, j] = (1.0 if i == j else 0.0) + c * Ks[s - 1, i, j]
                matmul(M, S, Ks[s], False)
        for i in range(NX):
            out[i] += h / 6.0 * (ks[0, i] + 2.0 * ks[1, i] + 2.0 * ks[2, i] + ks[3, i])
            for j in range(NX):
                S[i, j] = (1.0 if i == j else 0.0) + h / 6.0 * (
                    Ks[0, i, j] + 2.0 * Ks[1, i, j] + 2.0 * Ks[2, i, j] + Ks[3, i, j]
                )
        matmul(S, Phi, M, False)
        for i in range(NX):
            for j in range(NX):
                Phi[i, j] = M[i, j]


@kernel
def predict_rk4(vm, x, beta, h, n, cov, Qn, Phi, xp, tmp, ks, Ks, xs, M, S):
    """EKF time update on the RK4 model: ``x <- F(x, beta)``, ``cov <- Phi cov Phi' + Qn``."""
    rk4_step_jac(vm, x, beta, h, n, xp, Phi, ks, Ks, xs, M, S)
    for i in range(x.shape[0]):
        x[i] = xp[i]
    cov_predict(Phi, cov, Qn, tmp)
