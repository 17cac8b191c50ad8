"""PIQP against DAQP for a region-of-attraction sweep (issue 24, item 4): the same cases on each
backend, in this process, one after the other.

    python benchmarks/sweep_backends.py [--offsets -40:120:10] [--figs fig3,fig5,fig6]

For every case: both verdicts, the largest difference of the applied rudder angle over the run
(rad), the CPU time of the whole case (``time.process_time``: less sensitive than wall time to
a shared machine) and the median QP solve time per step. Then per figure: the regions of
attraction on each backend, the verdicts that differ, and the CPU ratio. DAQP is an optional
dependency (``pip install 'auvsim[daqp]'``).
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_lines  # noqa: E402

from auvsim.app.runner import simulate_scenario  # noqa: E402
from auvsim.app.sweep import parse_offsets  # noqa: E402
from auvsim.app.sweep.roa import intervals  # noqa: E402
from auvsim.results.metrics import is_converged  # noqa: E402
from auvsim.scenario import scenario_from_dict  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def run(path: Path, base: dict, offset: float, solver: str) -> tuple[dict, np.ndarray, float]:
    d = copy.deepcopy(base)
    d.setdefault("initial", {})["offset_m"] = float(offset)
    d.setdefault("controller", {})["qp_solver"] = solver
    sc = scenario_from_dict(d, str(path))
    t0 = time.process_time()
    tr, s, _ = simulate_scenario(sc, path.parent, str(path))
    cpu = time.process_time() - t0
    return s, np.array(tr.beta_rad[: tr.n], dtype=float), cpu


def fmt_iv(ivs) -> str:
    return " + ".join(f"[{lo:g}, {hi:g}]" for lo, hi in ivs) or "none"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--offsets", default="-40:120:10")
    ap.add_argument("--figs", default="fig3,fig5,fig6")
    args = ap.parse_args()
    offsets = parse_offsets(args.offsets)
    for line in machine_lines():
        print(line)
    print()
    print(
        "| scenario | offset [m] | PIQP verdict | DAQP verdict | max abs d beta [rad] | CPU PIQP / DAQP [s] | "
        "solve median PIQP / DAQP [ms] |"
    )
    print("|---|---|---|---|---|---|---|")
    totals = []
    for fig in [f for f in args.figs.split(",") if f]:
        (path,) = (ROOT / "scenarios" / "paper").glob(f"{fig}_*.yaml")
        base = yaml.safe_load(path.read_text(encoding="utf-8"))
        verdicts = {"piqp": {}, "daqp": {}}
        cpu = {"piqp": 0.0, "daqp": 0.0}
        differ, dmax = [], []
        # warm-up: the first case of each backend compiles or loads its kernels
        for solver in ("piqp", "daqp"):
            run(path, dict(base, duration_s=2.0), 0.0, solver)
        for off in offsets:
            sp, bp, cp = run(path, base, off, "piqp")
            sd, bd, cd = run(path, base, off, "daqp")
            n = min(len(bp), len(bd))
            d = float(np.nanmax(np.abs(bp[:n] - bd[:n]))) if n else float("nan")
            verdicts["piqp"][off] = [sp["verdict"]]
            verdicts["daqp"][off] = [sd["verdict"]]
            cpu["piqp"] += cp
            cpu["daqp"] += cd
            dmax.append(d)
            if sp["verdict"] != sd["verdict"]:
                differ.append(off)
            print(
                f"| {fig} | {off:g} | {sp['verdict']} | {sd['verdict']} | {d:.2e} | {cp:.3f} / {cd:.3f} | "
                f"{sp['solve_time_median_ms']:.4f} / {sd['solve_time_median_ms']:.4f} |",
                flush=True,
            )
        totals.append(
            (
                fig,
                fmt_iv(intervals(verdicts["piqp"], is_converged)),
                fmt_iv(intervals(verdicts["daqp"], is_converged)),
                differ,
                cpu["piqp"],
                cpu["daqp"],
                float(np.nanmedian(dmax)),
            )
        )
    print()
    print(
        "| scenario | region PIQP [m] | region DAQP [m] | verdicts that differ | CPU PIQP / DAQP [s] | ratio | "
        "median of max abs d beta [rad] |"
    )
    print("|---|---|---|---|---|---|---|")
    for fig, rp, rd, differ, cp, cd, dmed in totals:
        print(
            f"| {fig} | {rp} | {rd} | {', '.join(f'{o:g}' for o in differ) or 'none'} | {cp:.2f} / {cd:.2f} | "
            f"{cd / cp:.2f} | {dmed:.1e} |"
        )


if __name__ == "__main__":
    main()
