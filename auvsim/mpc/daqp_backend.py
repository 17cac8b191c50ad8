"""The DAQP backend (dual active set, warm-started from the last active set): the same arrays
and the same ``solve`` contract as :class:`auvsim.mpc.piqp_backend.DenseQP` (``controller.qp_solver:
daqp``). DAQP keeps its workspace between solves (``daqp.Model``: set up once, then updated),
so a step whose active set barely changes costs a few iterations.
"""

from __future__ import annotations

import time

import numpy as np

from .base import Status
from .qp import QPArrays

# DAQP exit flags -> auvsim status
_FLAGS = {
    1: Status.SOLVED,
    2: Status.SOLVED,
    -1: Status.PRIMAL_INFEASIBLE,
    -3: Status.DUAL_INFEASIBLE,
    -4: Status.MAX_ITER_REACHED,
}


def daqp_version() -> str:
    """The installed DAQP's version, or "" if it is not installed."""
    try:
        from importlib.metadata import version

        return version("daqp")
    except Exception:  # noqa: BLE001 - not installed or no metadata
        return ""


class DaqpQP(QPArrays):
    """The QP of :class:`~auvsim.mpc.qp.QPArrays` on DAQP."""

    def __init__(self, nz: int, m: int, max_iter: int, eps_abs: float, eps_rel: float):
        import daqp

        super().__init__(nz, m)
        self._nz, self._m = nz, m
        # DAQP takes C-ordered arrays: H is symmetric, so its C-ordered view is H itself (no copy);
        # G is copied. The stacked bounds (simple bounds first, then the rows of G) are views.
        self._Hc = self.H.T
        self._A = np.zeros((m, nz))
        self._bu = self.arena.span("x_u", "h_u")
        self._bl = self.arena.span("x_l", "h_l")
        self._model = daqp.Model()
        self._settings = {"iter_limit": int(max_iter) * 40, "primal_tol": float(eps_abs)}

    def solve(self, update_H: bool = True, update_G: bool = True, update_bounds: bool = True) -> int:
        """Solve with the current arrays; copy the solution to ``self.solution``; return the status."""
        mdl = self._model
        try:
            if self._m and (not self.ready or update_G):
                self._A[:] = self.G
            if not self.ready:
                mdl.setup(self._Hc, self.c, self._A, self._bu, self._bl)
                s = mdl.settings
                s.update(self._settings)
                mdl.settings = s
                self.ready = True
            else:
                bounds = update_bounds or self._m  # the stacked bounds hold the rows' bounds, which move
                mdl.update(
                    H=self._Hc if update_H else None,
                    f=self.c,
                    A=self._A if (self._m and update_G) else None,
                    bupper=self._bu if bounds else None,
                    blower=self._bl if bounds else None,
                )
            t0 = time.perf_counter()
            x, _, flag, info = mdl.solve()
            self.solve_time_s = time.perf_counter() - t0
        except (RuntimeError, ValueError, TypeError):
            self.iterations, self.solve_time_s, self.ready = 0, 0.0, False
            return Status.EXCEPTION
        self.iterations = int(info.get("iterations", 0))
        status = _FLAGS.get(int(flag), Status.NUMERICS)
        if status == Status.SOLVED:
            self.solution[:] = x
        return status
