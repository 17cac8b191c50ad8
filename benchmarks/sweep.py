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

from auvsim.app.sweep import LocalExecutor, load_sweep, run_sweep  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def run_cli(scenario, offsets, workers, out) -> float:
    """Wall time of the whole `auvsim sweep` command in a fresh process (pool start included)."""
    import shutil
    import subprocess

    exe = shutil.which("auvsim", path=str(Path(sys.executable).parent)) or "auvsim"
    cmd = [
        exe,
        "sweep",
        scenario,
        "--offsets",
        offsets,
        "--set",
        "controller.model=lti,ltv",
        "--set",
        "controller.weights.mode=constant,state_dependent",
        "--workers",
        str(workers),
        "-o",
        str(out),
        "--force",
        "-q",
        "--summary-only",
    ]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios/paper/fig5_ltv_const_50m.yaml"))
    ap.add_argument("--offsets", default="-40:150:10")
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    for line in machine_lines():
        print(line)
    spec = load_sweep(
        Path(args.scenario),
        args.offsets,
        ["controller.model=lti,ltv", "controller.weights.mode=constant,state_dependent"],
        None,
    )
    workers = [int(x) for x in args.workers.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        print("in-process run_sweep (the pool's start is paid once per process, by the first sweep):")
        inproc = {}
        for w in workers:
            out = Path(tmp) / f"sweep-{w}.h5"
            run_sweep(spec, out, LocalExecutor(w), summary_only=True, resume=False, force=True, refine=False)  # warm
            t0 = time.perf_counter()
            state = run_sweep(spec, out, LocalExecutor(w), summary_only=True, resume=False, force=True, refine=False)
            wall = time.perf_counter() - t0
            n = len(state.rows)
            case_sum = sum(r.wall_time_s for r in state.rows.values())
            inproc[w] = wall
            print(
                f"  workers={w}: {n} cases in {wall:.2f} s = {n / wall:.1f} cases/s; sum of case wall times / "
                f"workers = {case_sum / w:.2f} s (sweep / that = {wall / (case_sum / w):.2f})"
            )
        print(f"end to end, `auvsim sweep ... --summary-only -q` in a fresh process (median of {args.repeat}):")
        e2e = {}
        for w in workers:
            times = sorted(
                run_cli(args.scenario, args.offsets, w, Path(tmp) / f"cli-{w}.h5") for _ in range(args.repeat)
            )
            e2e[w] = times[len(times) // 2]
            print(
                f"  workers={w}: {e2e[w]:.2f} s = {len(spec.axes[next(iter(spec.axes))]) * 4 / e2e[w]:.1f} cases/s "
                f"(all: {', '.join(f'{t:.2f}' for t in times)})"
            )
    if 1 in inproc and 2 in inproc:
        print(f"speed-up 1 -> 2 workers: {inproc[1] / inproc[2]:.2f} in process, {e2e[1] / e2e[2]:.2f} end to end")


if __name__ == "__main__":
    main()
