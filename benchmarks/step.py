"""Per-phase cost of one control step, against the PIQP solve of the same step.

    python benchmarks/step.py [--duration-s 250] [--horizons 20,30,60]

For LTI and LTV, constant and state-dependent weight, and each horizon, one
closed-loop run of the paper's set-up (LTV from 50 m, LTI from 20 m: the
largest paper offset each converges from, so the rudder bound is active for a
good share of the steps) with the real loop (auvsim.loop.simulate.simulate) recording
the wall time of each phase. Prints medians and p95 in microseconds and the
ratio (whole step / PIQP solve), both medians of the same run. The first run
of each configuration is a warm-up (numba compilation, caches) and is discarded.

With the fused step (auvsim.loop.control_step) the estimator, the linearisation and the QP build are one
compiled call, shown as "before_qp" ("estimator" and "linearise" print as -); "update+plan"
is then the QP solver call minus its solve, and "recording" the compiled call after the QP
(plan, slacks, the trajectory's row).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_lines  # noqa: E402

from auvsim.loop.simulate import PHASES, simulate  # noqa: E402
from auvsim.loop.system import build  # noqa: E402
from auvsim.scenario import scenario_from_dict  # noqa: E402


def scenario(model, mode, N, duration, qp_solver="piqp"):
    return scenario_from_dict({
        "name": f"bench-{model}-{mode}-{N}", "seed": 5, "duration_s": duration, "dt_s": 0.2,
        "initial": {"offset_m": 50.0 if model == "ltv" else 20.0},
        "controller": {"model": model, "horizon_steps": N, "beta_max_rad": 0.5, "qp_solver": qp_solver,
                       "weights": {"mode": mode, "Pc": 150, "Rc": 10, "a": 0.2, "b": 5}},
    }, "benchmark")


def measure(model, mode, N, duration, qp_solver="piqp"):
    sc = scenario(model, mode, N, duration, qp_solver)
    simulate(build(sc))  # warm-up
    ph = np.full((sc.n_steps, len(PHASES)), np.nan)
    tr = simulate(build(sc), phases=ph)
    n = tr.n
    return ph[:n], tr.solve_time_s[:n], tr.end_reason


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=250.0)
    ap.add_argument("--horizons", default="20,30,60")
    ap.add_argument("--qp-solvers", default="piqp,daqp", help="QP backends to measure (daqp: if installed)")
    args = ap.parse_args()
    for line in machine_lines():
        print(line)
    cols = ["estimator", "linearise", "qp_build|before_qp", "update+plan", "qp_solve", "recording", "whole_step"]
    print("median / p95 per phase in microseconds; ratio = median whole step / median QP solve of the same run;"
          " vs PIQP = median whole step / median PIQP solve of the PIQP run")
    solvers = [q for q in args.qp_solvers.split(",") if q != "daqp" or importlib.util.find_spec("daqp")]
    piqp_solve = {}
    print(f"{'config':<33}" + "".join(f"{c:>18}" for c in cols) + f"{'ratio':>8}{'vs PIQP':>9}")
    for model in ("lti", "ltv"):
        for mode in ("constant", "state_dependent"):
            for N, qs in ((int(x), q) for x in args.horizons.split(",") for q in solvers):
                ph, solve, end = measure(model, mode, N, args.duration_s, qs)
                piqp_solve.setdefault((model, mode, N), np.nanmedian(solve))
                upd = ph[:, 3] - solve  # mpc.solve() minus the PIQP solve() call
                table = [ph[:, 0], ph[:, 1], ph[:, 2], upd, solve, ph[:, 4], ph[:, 5]]
                cells = "".join(f"{np.nanmedian(a) * 1e6:9.1f}/{np.nanpercentile(a, 95) * 1e6:<8.1f}"
                                if np.isfinite(a).any() else f"{'-':>9} {'':<8}" for a in table)
                ratio = np.nanmedian(ph[:, 5]) / np.nanmedian(solve)
                vs = np.nanmedian(ph[:, 5]) / piqp_solve[(model, mode, N)]
                print(f"{model + ' ' + mode + ' N=' + str(N) + ' ' + qs:<33}{cells}{ratio:8.2f}{vs:9.2f}"
                      + ("" if end == "completed" else f"  ({end})"))


if __name__ == "__main__":
    main()
