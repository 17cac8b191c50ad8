"""The one module that imports PIQP: a dense solver set up once and updated every step.

Status codes are PIQP's (``1`` solved, negative = failure); auvsim adds
``STATUS_NOT_RUN`` for a step whose QP was not solved (the run had ended) and
``STATUS_EXCEPTION`` for a solver call that raised.
"""

from __future__ import annotations

import time

import numpy as np
import piqp

STATUS_NOT_RUN = 0
STATUS_EXCEPTION = -100
STATUS_NAMES = {int(getattr(piqp, k).value): k.removeprefix("PIQP_").lower() for k in dir(piqp) if k.startswith("PIQP_")}
STATUS_NAMES[STATUS_NOT_RUN] = "not_run"
STATUS_NAMES[STATUS_EXCEPTION] = "exception"
STATUS_NAMES[-4] = "time_limit_reached"  # NMPC (IPOPT) only
SOLVED = int(piqp.PIQP_SOLVED.value)


class DenseQP:
    """``min 1/2 z'Hz + c'z`` s.t. ``h_l <= G z <= h_u``, ``x_l <= z <= x_u`` on PIQP's dense backend.

    The arrays ``H`` (Fortran order), ``c``, ``G`` (Fortran order, or ``None``), ``h_l``,
    ``h_u``, ``x_l``, ``x_u`` belong to this object: the caller fills them in place and
    calls :meth:`solve`, which sets the solver up on the first call and updates it after.
    """

    def __init__(self, nz: int, m: int, max_iter: int, eps_abs: float, eps_rel: float):
        self.H = np.zeros((nz, nz), order="F")
        self.c = np.zeros(nz)
        self.G = np.zeros((m, nz), order="F") if m else None
        self.h_l = np.full(m, -np.inf) if m else None
        self.h_u = np.full(m, np.inf) if m else None
        self.x_l = np.full(nz, -np.inf)
        self.x_u = np.full(nz, np.inf)
        self.z = np.zeros(nz)
        self._solver = piqp.DenseSolver()
        st = self._solver.settings
        st.verbose = False
        st.max_iter = max_iter
        st.eps_abs = eps_abs
        st.eps_rel = eps_rel
        st.preconditioner_reuse_on_update = True
        self._ready = False
        self.iterations = 0
        self.solve_time_s = 0.0

    def solve(self, update_H: bool = True, update_G: bool = True, update_bounds: bool = True) -> int:
        """Solve with the current arrays; copy the solution to ``self.z``; return the status code.
        The flags say which arrays changed since the last call (``c`` always does)."""
        s = self._solver
        try:
            if not self._ready:
                s.setup(self.H, self.c, None, None, self.G, self.h_l, self.h_u, self.x_l, self.x_u)
                self._ready = True
            elif self.G is None:
                if update_bounds:
                    s.update(P=self.H if update_H else None, c=self.c, x_l=self.x_l, x_u=self.x_u)
                else:
                    s.update(P=self.H if update_H else None, c=self.c)
            else:
                s.update(P=self.H if update_H else None, c=self.c, G=self.G if update_G else None,
                         h_l=self.h_l, h_u=self.h_u, x_l=self.x_l, x_u=self.x_u)
            t0 = time.perf_counter()
            status = int(s.solve().value)
            self.solve_time_s = time.perf_counter() - t0
        except (RuntimeError, ValueError) as exc:  # PIQP raises on invalid data
            self.last_error = str(exc)
            self.iterations = 0
            self.solve_time_s = 0.0
            self._ready = False
            return STATUS_EXCEPTION
        self.iterations = int(s.result.info.iter)
        if status == SOLVED:
            self.z[:] = s.result.x  # result.x is a live view: copy
        return status
