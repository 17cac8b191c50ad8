"""Where the control step's time goes outside the PIQP solve, part by part, for every vehicle model.

    python benchmarks/step_parts.py [--models remus100,dsrv,user] [--batches 300]

Issue 32 asks the LTV step for at most 1.4x its own PIQP solve. The step is the fused control
step of :class:`auvsim.loop.control_step.FusedStep`: one compiled call before the QP, PIQP's
``update`` and ``solve``, one compiled call after it, and the Python between them. This script
times each part on its own, on the arrays of a real run (the LTV fig7-like set-up of
``benchmarks/step.py``, N = 30, after a warm-up run): the minimum over ``--batches`` batches of
calls, which a busy machine inflates less than a median (a batch the scheduler interrupted is
simply not the minimum). Printed per model, in microseconds:

- ``dispatch``: a compiled function that does nothing, called with the arguments of the call
  before (after) the QP (the run's arrays by address in one table, :mod:`auvsim.core.addressed`,
  and the step's numbers): numba's argument checking alone;
- ``ekf``, ``linearise``, ``build``: the filter's cycle and the controller's two kernels, each
  called on its own (each includes one dispatch of its own, smaller arguments);
- ``piqp update``: PIQP's ``update`` with the arrays the LTV step passes (H, c, bounds), and with
  ``c`` alone (PIQP unscales and rescales its data and refreshes its KKT system either way);
- ``sum of the parts``: ``before_qp + after_qp + piqp update``, the step's work outside the solve
  but for the Python that calls them (``benchmarks/step.py`` measures the whole step in a run);
- ``run's median solve``: for scale, the median PIQP solve of the warm run (as the step's ratio
  uses it; a busy machine inflates it).

The whole step is not timed here: :meth:`FusedStep.step` called again on one state re-solves a QP
PIQP has just solved, which is not a run's step.

The parts do not add up exactly (each timed alone, in its own cache state); they say which parts
could give the microseconds a ratio target needs.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_lines  # noqa: E402
from step import USER_FILES, load_model_file, model_scenario  # noqa: E402

from auvsim.estimation.ekf import ekf_cycle  # noqa: E402
from auvsim.loop.control_step import FusedStep, after_qp_at, before_qp_at, control_records  # noqa: E402
from auvsim.loop.simulate import compiled_form, simulate  # noqa: E402
from auvsim.loop.system import build  # noqa: E402
from auvsim.mpc import condensed as _c  # noqa: E402


@numba.njit
def _nothing8(a0, a1, a2, a3, a4, a5, a6, a7):
    return 0


@numba.njit
def _nothing6(a0, a1, a2, a3, a4, a5):
    return 0


def best_us(fn, args, batches: int, per_batch: int = 20) -> float:
    """The minimum over ``batches`` of the mean time of ``per_batch`` calls ``fn(*args)``, in us."""
    best = math.inf
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(per_batch):
            fn(*args)
        best = min(best, (time.perf_counter() - t0) / per_batch)
    return best * 1e6


def parts(vehicle: str, batches: int) -> dict:
    sc = model_scenario(vehicle, "ltv", "state_dependent", 50.0, 30.0, "piqp")
    simulate(build(sc))  # warm-up: every kernel compiled or loaded
    system = build(sc)
    tr = simulate(system)
    solve_median = statistics.median(tr.solve_time_s[: tr.n]) * 1e6
    form, ekf_form = compiled_form(system.controller), compiled_form(system.ekf)
    f = FusedStep(form, ekf_form, system.ekf, system.ekf.x, control_records(tr), tr.est_flags)
    y = np.array([float(system.scenario.reference.altitude_m)])
    T = f._table.table
    before = (T, 0, 5, 0.0, y, 0.0, 0.0, True)
    after = (T, True, 1, 5, 1e-5, 5)
    _nothing8(*before)
    _nothing6(*after)
    a = f._arrays
    vm = (a["mP"], a["mF"])
    mb, ms, qb, qs, qidx = a["mb"], a["ms"], a["qb"], a["qs"], a["qidx"]
    qp = f.ctrl.qp
    s = qp._solver if hasattr(qp, "_solver") else None
    out = {
        "dispatch before": best_us(_nothing8, before, batches),
        "dispatch after": best_us(_nothing6, after, batches),
        "ekf": best_us(ekf_cycle, (0, (a["eP"], a["eF"]), a["eb"].copy(), a["es"], 0.0, y, 0.0), batches),
        "linearise": best_us(_c.mpc_linearise, (vm, f.x_hat, mb, ms), batches),
        "build": best_us(_c.mpc_build, (vm, f.x_hat, mb, ms, qb, qs, qidx, 0.0, True), batches),
        "before_qp": best_us(before_qp_at, before, batches),
        "after_qp": best_us(after_qp_at, after, batches),
    }
    if s is not None:
        out["piqp update"] = best_us(s.update, (qp.H, qp.c, None, None, None, None, None, qp.x_l, qp.x_u), batches)
        out["piqp update c"] = best_us(s.update, (None, qp.c), batches)
    out["sum of the parts"] = out["before_qp"] + out["after_qp"] + out.get("piqp update", 0.0)
    out["run's median solve"] = solve_median
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="remus100,dsrv,user")
    ap.add_argument("--batches", type=int, default=300)
    args = ap.parse_args()
    for line in machine_lines():
        print(line)
    models = []
    for m in args.models.split(","):
        models.extend(load_model_file(USER_FILES[0]) if m == "user" else [m])
    rows = {m: parts(m, args.batches) for m in models}
    names = list(next(iter(rows.values())))
    print(f"\nLTV fig7-like step, N = 30, min over {args.batches} batches [us]\n")
    print("| part | " + " | ".join(models) + " |")
    print("|---|" + "---|" * len(models))
    for n in names:
        print(f"| {n} | " + " | ".join(f"{rows[m].get(n, math.nan):.2f}" for m in models) + " |")


if __name__ == "__main__":
    main()
