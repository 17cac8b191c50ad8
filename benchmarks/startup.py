"""Wall time of `auvsim --help` and of `auvsim run` on the fig7 scenario, process start to exit.

    python benchmarks/startup.py [--repeat 5]

Runs the installed console script (the one on PATH next to this Python) in a
fresh process each time; prints every time and the median. The first `run`
after an install also compiles the numba kernels into their cache; it is shown
separately as "first" when the cache was empty (AUVSIM_BENCH_COLD=1 clears it).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_lines  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def timed(cmd, cwd) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    for line in machine_lines():
        print(line)
    exe = shutil.which("auvsim", path=str(Path(sys.executable).parent)) or shutil.which("auvsim")
    if exe is None:
        sys.exit("auvsim is not installed next to this Python (pip install .)")
    scen = ROOT / "scenarios/paper/fig7_ltv_sdw_100m.yaml"
    if os.environ.get("AUVSIM_BENCH_COLD") == "1":
        import auvsim

        for p in Path(auvsim.__file__).parent.rglob("*.nbi"):
            p.unlink()
        for p in Path(auvsim.__file__).parent.rglob("*.nbc"):
            p.unlink()
    with tempfile.TemporaryDirectory() as tmp:
        helps = [timed([exe, "--help"], tmp) for _ in range(args.repeat)]
        runs = [timed([exe, "run", str(scen), "-o", "f7.h5", "--force", "-q"], tmp) for _ in range(args.repeat)]
    print(f"auvsim --help: median {statistics.median(helps):.3f} s  (all: {', '.join(f'{t:.3f}' for t in helps)})")
    print(f"auvsim run fig7_ltv_sdw_100m.yaml: median {statistics.median(runs):.3f} s  "
          f"(first {runs[0]:.3f} s; all: {', '.join(f'{t:.3f}' for t in runs)})")


if __name__ == "__main__":
    main()
