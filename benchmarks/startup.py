"""Wall time of `auvsim --help` and of `auvsim run` on the fig7 scenario, process start to exit.

    python benchmarks/startup.py [--repeat 5] [--without-prebuilt] [--dask]

Runs the installed console script (the one on PATH next to this Python) in a
fresh process each time; prints every time and the median. The first `run` of
the series is the first after an install when numba's own cache is empty
(AUVSIM_BENCH_COLD=1 empties it first, in the package's folders and in
NUMBA_CACHE_DIR; the prebuilt kernels of the wheel stay, as an install leaves
them). `--without-prebuilt` runs the series as an install without prebuilt
kernels would (AUVSIM_PREBUILT_DIR pointing at an empty folder, so the first run
compiles); with AUVSIM_BENCH_COLD=1 that first run is the compile's cost.

`--dask` also times a one-case sweep on a Dask cluster whose single worker is a
new process (LocalCluster, free ports, no dashboard): the first case on a new
worker (imports and kernel loading included), then the same on the now warm
worker. Needs `pip install ".[dask]"`.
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
SCENARIO = ROOT / "scenarios/paper/fig7_ltv_sdw_100m.yaml"


def timed(cmd, cwd, env=None) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    return time.perf_counter() - t0


def empty_numba_cache() -> int:
    """Remove numba's own cache of auvsim's kernels (not the wheel's prebuilt folder); returns the
    number of files removed."""
    import auvsim
    from auvsim.core.jit import PREBUILT_DIR

    roots = [Path(auvsim.__file__).parent] + (
        [Path(os.environ["NUMBA_CACHE_DIR"])] if os.environ.get("NUMBA_CACHE_DIR") else []
    )
    n = 0
    for root in roots:
        for p in list(root.rglob("*.nbi")) + list(root.rglob("*.nbc")):
            if not p.resolve().is_relative_to(PREBUILT_DIR.resolve()):
                p.unlink()
                n += 1
    return n


def dask_first_case(exe: str, tmp: str, env: dict) -> tuple[float, float]:
    """(first case on a new worker, the same on the warm worker): each a whole one-case
    ``auvsim sweep --dask`` of 100 s of fig. 7, process start to exit, s."""
    from dask.distributed import LocalCluster

    short = Path(tmp) / "f7-100s.yaml"
    short.write_text(SCENARIO.read_text().replace("duration_s: 250", "duration_s: 100"), encoding="utf-8")
    with LocalCluster(
        n_workers=1, processes=True, threads_per_worker=1, dashboard_address=":0", scheduler_port=0
    ) as cluster:
        return tuple(
            timed(
                [
                    exe,
                    "sweep",
                    str(short),
                    "--offsets",
                    "50:50:10",
                    "--dask",
                    cluster.scheduler_address,
                    "--summary-only",
                    "-o",
                    f"d{i}.h5",
                    "-q",
                ],
                tmp,
                env,
            )
            for i in range(2)
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--without-prebuilt", action="store_true", help="as an install without prebuilt kernels")
    ap.add_argument("--dask", action="store_true", help="also the first case on a new Dask worker")
    args = ap.parse_args()
    for line in machine_lines():
        print(line)
    exe = shutil.which("auvsim", path=str(Path(sys.executable).parent)) or shutil.which("auvsim")
    if exe is None:
        sys.exit("auvsim is not installed next to this Python (pip install .)")
    cold = os.environ.get("AUVSIM_BENCH_COLD") == "1"
    if cold:
        print(f"numba's own cache emptied ({empty_numba_cache()} files)")
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ)
        if args.without_prebuilt:
            env["AUVSIM_PREBUILT_DIR"] = str(Path(tmp) / "no-prebuilt-kernels")
        helps = [timed([exe, "--help"], tmp, env) for _ in range(args.repeat)]
        runs = [
            timed([exe, "run", str(SCENARIO), "-o", "f7.h5", "--force", "-q"], tmp, env) for _ in range(args.repeat)
        ]
        dask = dask_first_case(exe, tmp, env) if args.dask else None
    what = "without prebuilt kernels" if args.without_prebuilt else "with the wheel's prebuilt kernels"
    print(f"auvsim --help: median {statistics.median(helps):.3f} s  (all: {', '.join(f'{t:.3f}' for t in helps)})")
    print(
        f"auvsim run {SCENARIO.name} ({what}{', numba cache empty at first' if cold else ''}): "
        f"median {statistics.median(runs):.3f} s  (first {runs[0]:.3f} s; all: {', '.join(f'{t:.3f}' for t in runs)})"
    )
    if dask is not None:
        print(
            f"one-case Dask sweep, 100 s of fig. 7: first case on a new worker {dask[0]:.2f} s, "
            f"on the warm worker {dask[1]:.2f} s"
        )


if __name__ == "__main__":
    main()
