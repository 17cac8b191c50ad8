"""Peak resident memory of the parent process during a 2,000-case --summary-only sweep.

    python benchmarks/memory.py [--cases 2000] [--workers 2] [--duration-s 250]

``--cases 10000 --duration-s 25`` is issue 14's 10^4-case sweep at a tenth of the paper's
run length (125 steps a case), so that it takes minutes, not an hour: what it measures is
the sweep's own cost per case and its memory, which do not depend on the run length.

The sweep runs in this process (the parent); the workers are separate
processes. Prints the parent's peak resident set (VmHWM from /proc) before and
after, and the wall time.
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


def vm(key: str) -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=2000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration-s", type=float, default=None)
    args = ap.parse_args()
    for line in machine_lines():
        print(line)
    n_off = args.cases // 4
    spec = load_sweep(
        ROOT / "scenarios/paper/fig5_ltv_const_50m.yaml",
        f"-40:{-40 + (n_off - 1) * 0.4:.1f}:0.4",
        ["controller.model=lti,ltv", "controller.weights.mode=constant,state_dependent"]
        + ([f"duration_s={args.duration_s:g}"] if args.duration_s else []),
        None,
    )
    print(f"parent peak RSS before: {vm('VmHWM'):.0f} MB")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        state = run_sweep(
            spec,
            Path(tmp) / "big.h5",
            LocalExecutor(args.workers),
            summary_only=True,
            resume=False,
            force=True,
            refine=False,
        )
        wall = time.perf_counter() - t0
        size = (Path(tmp) / "big.h5").stat().st_size / 1e6
    print(f"{len(state.rows)} cases in {wall:.1f} s with {args.workers} workers; file {size:.1f} MB")
    print(
        f"{len(state.rows) / wall:.1f} cases/s; "
        f"sum of case wall times {sum(r.wall_time_s for r in state.rows.values()):.1f} s"
    )
    print(f"parent peak RSS after: {vm('VmHWM'):.0f} MB (current {vm('VmRSS'):.0f} MB)")


if __name__ == "__main__":
    main()
