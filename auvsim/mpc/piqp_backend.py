"""The PIQP backend, the one module that imports PIQP: a dense solver set up once and updated
every step.

Status codes are :class:`auvsim.mpc.base.Status` (PIQP's own values, checked against
PIQP's enum at import, plus auvsim's for a step not run and a solver call that raised).
"""

from __future__ import annotations

from time import perf_counter as _now

import numpy as np
import piqp

from .base import Status
from .qp import QPArrays

for _k in dir(piqp):  # PIQP's codes must be the ones Status names
    if _k.startswith("PIQP_") and int(getattr(piqp, _k).value) != Status[_k.removeprefix("PIQP_")]:
        raise ImportError(
            f"PIQP {piqp.__version__}: {_k} = {int(getattr(piqp, _k).value)}, "
            f"not the {int(Status[_k.removeprefix('PIQP_')])} auvsim records"
        )


_SOLVED = int(Status.SOLVED)
_copyto = np.copyto  # looked up once: 0.08 us less than a slice assignment per step


class DenseQP(QPArrays):
    """The default backend: PIQP's dense interior-point solver."""

    def __init__(self, nz: int, m: int, max_iter: int, eps_abs: float, eps_rel: float):
        super().__init__(nz, m)
        self._solver = piqp.DenseSolver()
        st = self._solver.settings
        st.verbose = False
        st.max_iter = max_iter
        st.eps_abs = eps_abs
        st.eps_rel = eps_rel
        st.preconditioner_reuse_on_update = True

    def solve(self, update_H: bool = True, update_G: bool = True, update_bounds: bool = True) -> int:
        """Solve with the current arrays; copy the solution to ``self.solution``; return the status code.
        The flags say which arrays changed since the last call (``c`` always does)."""
        status = self.solve_leaving(update_H, update_G, update_bounds)
        if status == _SOLVED:
            _copyto(self.solution, self._x)  # result.x is a live view: copy
        return status

    def solve_leaving(self, update_H: bool = True, update_G: bool = True, update_bounds: bool = True) -> int:
        """:meth:`solve` without the copy: a solved QP's solution is PIQP's live result, which
        :attr:`result_x` points at (the fused step copies it in its compiled call: 0.3-0.5 us less
        than ``np.copyto`` from Python)."""
        s = self._solver
        try:
            if not self.ready:
                s.setup(self.H, self.c, None, None, self.G, self.h_l, self.h_u, self.x_l, self.x_u)
                # PIQP's result, its x and its info are live: looked up once per set-up
                res = s.result
                self._x, self._info = res.x, res.info
                self.result_x = self._x
                self.ready = True
            else:  # positional: PIQP's binding parses keywords slower (about 2 us a call)
                H = self.H if update_H else None
                if self.G is None:
                    if update_bounds:
                        s.update(H, self.c, None, None, None, None, None, self.x_l, self.x_u)
                    else:
                        s.update(H, self.c)
                else:
                    s.update(
                        H, self.c, None, None, self.G if update_G else None, self.h_l, self.h_u, self.x_l, self.x_u
                    )
            t0 = _now()
            status = int(s.solve())  # the enum's int: 0.27 us less than int(.value)
            self.solve_time_s = _now() - t0
        except (RuntimeError, ValueError):  # PIQP raises on invalid data
            self.iterations = 0
            self.solve_time_s = 0.0
            self.ready = False
            return Status.EXCEPTION
        self.iterations = self._info.iter
        return status
