"""A toy QP backend: a primal active-set method for the box-constrained QP
``min 1/2 z'Hz + c'z, x_l <= z <= x_u`` in NumPy (no constraint rows: a controller with
state or rate bounds gets INVALID_SETTINGS at every step, which the loop records)."""

from __future__ import annotations

import time

import numpy as np

from auvsim.mpc import Status
from auvsim.mpc.backends import register
from auvsim.mpc.qp import QPArrays


class BoxQP(QPArrays):
    def __init__(self, nz, m, max_iter, eps_abs, eps_rel):
        super().__init__(nz, m)
        self.max_iter, self.tol = max_iter, max(eps_abs, 1e-12)

    def solve(self, update_H=True, update_G=True, update_bounds=True):
        if self.G is not None:
            return Status.INVALID_SETTINGS
        t0 = time.perf_counter()
        H, c, lo, hi = self.H, self.c, self.x_l, self.x_u
        z = np.clip(self.solution if self.ready else np.zeros_like(c), lo, hi)
        at = np.where(z <= lo, -1, np.where(z >= hi, 1, 0))  # -1 at the lower bound, 1 at the upper
        self.ready = True
        for it in range(1, self.max_iter + 1):
            free = at == 0
            z = np.where(at < 0, lo, np.where(at > 0, hi, z))
            if free.any():
                rhs = -(c[free] + H[np.ix_(free, ~free)] @ z[~free])
                z[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
            low, up = free & (z < lo - self.tol), free & (z > hi + self.tol)
            if low.any() or up.any():  # bounds violated: make them active
                at[low], at[up] = -1, 1
                continue
            g = H @ z + c  # the multipliers of the active bounds: g >= 0 at a lower one, <= 0 at an upper one
            wrong = np.where(at < 0, -g, np.where(at > 0, g, 0.0))  # > 0: the bound pushes the wrong way
            j = int(np.argmax(wrong))
            if wrong[j] <= self.tol:
                self.solution[:] = np.clip(z, lo, hi)
                self.iterations, self.solve_time_s = it, time.perf_counter() - t0
                return Status.SOLVED
            at[j] = 0  # release the bound that pushes most
        self.iterations, self.solve_time_s = self.max_iter, time.perf_counter() - t0
        return Status.MAX_ITER_REACHED


register("toy_box", lambda: BoxQP)
