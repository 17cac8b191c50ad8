"""The QP every backend solves, as arrays the controller fills in place (:class:`QPArrays`).

The backends import it: :mod:`auvsim.mpc.piqp_backend` (PIQP) and :mod:`auvsim.mpc.daqp_backend`
(DAQP); :mod:`auvsim.mpc.backends`, above them, picks one by ``controller.qp_solver``.
"""

from __future__ import annotations

import numpy as np

from ..core.jit import Arena


class QPArrays:
    """The data of every backend: ``min 1/2 z'Hz + c'z`` s.t. ``h_l <= G z <= h_u``,
    ``x_l <= z <= x_u``. The arrays ``H`` (Fortran order), ``c``, ``G`` (Fortran order, or
    ``None``), ``h_l``, ``h_u``, ``x_l``, ``x_u`` belong to the backend: the caller fills them
    in place and calls ``solve(update_H, update_G, update_bounds) -> status``, which sets the
    solver up on the first call and updates it after; ``solution``, ``iterations`` and
    ``solve_time_s`` hold the last solve's result. :meth:`solve_leaving` is ``solve`` for a caller
    that copies the solution itself, from :attr:`result_x`."""

    def __init__(self, nz: int, m: int):
        # the arrays are views of one buffer (one argument of the fused step); G, h_l, h_u of
        # size 0 when there are no constraint rows
        # (x_l, h_l) and (x_u, h_u) back to back: DAQP's stacked bounds are views
        self.arena = Arena(
            {
                "H": ((nz, nz), "F"),
                "c": (nz,),
                "G": ((m, nz), "F"),
                "x_l": (nz,),
                "h_l": (m,),
                "x_u": (nz,),
                "h_u": (m,),
                "solution": (nz,),
            }
        )
        a = self.arena
        self.H, self.c, self.x_l, self.x_u = a["H"], a["c"], a["x_l"], a["x_u"]
        self.G = a["G"] if m else None
        self.h_l = a["h_l"] if m else None
        self.h_u = a["h_u"] if m else None
        a["h_l"][:], a["h_u"][:], self.x_l[:], self.x_u[:] = -np.inf, np.inf, -np.inf, np.inf
        self.solution = a["solution"]
        self.result_x = self.solution  # where solve_leaving leaves a solved QP's solution
        self.ready = False
        self.iterations = 0
        self.solve_time_s = 0.0

    def solve_leaving(self, update_H: bool = True, update_G: bool = True, update_bounds: bool = True) -> int:
        """:meth:`solve`, for a caller that copies a solved QP's solution from :attr:`result_x`
        itself (the fused step's compiled call after the QP, :mod:`auvsim.loop.control_step`): a
        backend whose solver keeps its result in an array of its own may leave it there and point
        ``result_x`` at it (valid until the next solve). Here: ``solve``, and ``result_x`` is
        ``solution``."""
        return self.solve(update_H, update_G, update_bounds)
