"""The one module that imports PIQP: a dense solver set up once and updated every step.

Status codes are :class:`auvsim.mpc.base.Status` (PIQP's own values, checked against
PIQP's enum at import, plus auvsim's for a step not run and a solver call that raised).
"""

from __future__ import annotations

from time import perf_counter as _now

import numpy as np
import piqp

from ..jit import Arena
from .base import Status

for _k in dir(piqp):  # PIQP's codes must be the ones Status names
    if _k.startswith("PIQP_") and int(getattr(piqp, _k).value) != Status[_k.removeprefix("PIQP_")]:
        raise ImportError(f"PIQP {piqp.__version__}: {_k} = {int(getattr(piqp, _k).value)}, "
                          f"not the {int(Status[_k.removeprefix('PIQP_')])} auvsim records")


_SOLVED = int(Status.SOLVED)


class QPArrays:
    """The data of every backend: ``min 1/2 z'Hz + c'z`` s.t. ``h_l <= G z <= h_u``,
    ``x_l <= z <= x_u``. The arrays ``H`` (Fortran order), ``c``, ``G`` (Fortran order, or
    ``None``), ``h_l``, ``h_u``, ``x_l``, ``x_u`` belong to the backend: the caller fills them
    in place and calls ``solve(update_H, update_G, update_bounds) -> status``, which sets the
    solver up on the first call and updates it after; ``solution``, ``iterations`` and
    ``solve_time_s`` hold the last solve's result."""

    def __init__(self, nz: int, m: int):
        # the arrays are views of one buffer (one argument of the fused step); G, h_l, h_u of
        # size 0 when there are no constraint rows
        # (x_l, h_l) and (x_u, h_u) back to back: DAQP's stacked bounds are views
        self.arena = Arena({"H": ((nz, nz), "F"), "c": (nz,), "G": ((m, nz), "F"), "x_l": (nz,), "h_l": (m,),
                            "x_u": (nz,), "h_u": (m,), "solution": (nz,)})
        a = self.arena
        self.H, self.c, self.x_l, self.x_u = a["H"], a["c"], a["x_l"], a["x_u"]
        self.G = a["G"] if m else None
        self.h_l = a["h_l"] if m else None
        self.h_u = a["h_u"] if m else None
        a["h_l"][:], a["h_u"][:], self.x_l[:], self.x_u[:] = -np.inf, np.inf, -np.inf, np.inf
        self.solution = a["solution"]
        self.ready = False
        self.iterations = 0
        self.solve_time_s = 0.0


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
        s = self._solver
        try:
            if not self.ready:
                s.setup(self.H, self.c, None, None, self.G, self.h_l, self.h_u, self.x_l, self.x_u)
                # PIQP's result, its x and its info are live: looked up once per set-up
                res = s.result
                self._x, self._info = res.x, res.info
                self.ready = True
            else:  # positional: PIQP's binding parses keywords slower (about 2 us a call)
                H = self.H if update_H else None
                if self.G is None:
                    if update_bounds:
                        s.update(H, self.c, None, None, None, None, None, self.x_l, self.x_u)
                    else:
                        s.update(H, self.c)
                else:
                    s.update(H, self.c, None, None, self.G if update_G else None, self.h_l, self.h_u, self.x_l,
                             self.x_u)
            t0 = _now()
            status = int(s.solve().value)
            self.solve_time_s = _now() - t0
        except (RuntimeError, ValueError):  # PIQP raises on invalid data
            self.iterations = 0
            self.solve_time_s = 0.0
            self.ready = False
            return Status.EXCEPTION
        self.iterations = self._info.iter
        if status == _SOLVED:
            self.solution[:] = self._x  # result.x is a live view: copy
        return status


def qp_backend(name: str):
    """The QP backend class of ``controller.qp_solver`` (PIQP, or DAQP if installed)."""
    if name == "daqp":
        from .daqp_backend import DaqpQP

        return DaqpQP
    return DenseQP


def qp_available(name: str) -> str | None:
    """None if the backend can run here, else why not."""
    if name == "daqp":
        from .daqp_backend import daqp_version

        return None if daqp_version() else "qp_solver 'daqp' needs DAQP, which is not installed; pip install 'auvsim[daqp]'"
    return None
