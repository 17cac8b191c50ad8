"""Cases per second of a fixed sweep with 1 and 2 local workers, and the speed-up.

    python benchmarks/sweep.py [--offsets -40:150:10] [--duration-s 250]

The default sweep is the one of the sweep issue's done-when command:
fig5 scenario, offsets -40:150:10, controller.model = lti, ltv,
controller.weights.mode = constant, state_dependent (80 cases), --summary-only.
It also reports the sum of the cases' own wall times divided by the workers,
the bound a sweep must not be slower than.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_lines  # noqa: E402

from auvsim.sweep import LocalExecutor, load_sweep, run_sweep  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios/paper/fig5_ltv_const_50m.yaml"))
    ap.add_argument("--offsets", default="-40:150:10")
    ap.add_argument("--workers", default="1,2")
    args = ap.parse_args()
    for line in machine_lines():
        print(line)
    spec = load_sweep(Path(args.scenario), args.offsets,
                      ["controller.model=lti,ltv", "controller.weights.mode=constant,state_dependent"], None)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for w in (int(x) for x in args.workers.split(",")):
            out = Path(tmp) / f"sweep-{w}.h5"
            t0 = time.perf_counter()
            state = run_sweep(spec, out, LocalExecutor(w), summary_only=True, resume=False, force=True, refine=False)
            wall = time.perf_counter() - t0
            n = len(state.rows)
            case_sum = sum(r.wall_time_s for r in state.rows.values())
            results[w] = wall
            print(f"workers={w}: {n} cases in {wall:.1f} s = {n / wall:.2f} cases/s; "
                  f"sum of case wall times / workers = {case_sum / w:.1f} s (ratio {wall / (case_sum / w):.2f})")
    if 1 in results and 2 in results:
        print(f"speed-up 1 -> 2 workers: {results[1] / results[2]:.2f}")


if __name__ == "__main__":
    main()
