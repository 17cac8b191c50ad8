"""Sweep throughput (issue 14, item 4): the cost of a case against the sum of its steps, and
cases per second from the local process pool and from Dask at 1 and 2 workers.

    python benchmarks/throughput.py [--cases 400] [--workers 1,2] [--executors local,dask]

1. A case of 1,250 steps (fig. 5, 250 s, LTV): the wall time of the whole case
   (``auvsim.simulate``: building the system, warm-up, the loop, the summary) against the sum
   of its recorded control-step times; the target is a ratio <= 1.2.
2. A --summary-only sweep of ``--cases`` cases (offsets x seeds of fig. 5) in this process,
   through the local pool (forkserver workers) and through a Dask LocalCluster (one thread per
   worker process), at each worker count: cases per second and the speed-up from 1 to 2 workers
   (target >= 1.8 on 400 cases). Each executor runs a small warm-up sweep first (worker start,
   numba cache load), which is not timed.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_lines  # noqa: E402

import auvsim  # noqa: E402
from auvsim.app.sweep import DaskExecutor, LocalExecutor, load_sweep, run_sweep  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIG5 = ROOT / "scenarios/paper/fig5_ltv_const_50m.yaml"


def case_against_steps(repeat: int) -> None:
    """Part 1: whole case / sum of its step times, for ``repeat`` runs of fig. 5."""
    sc = auvsim.load_scenario(FIG5)
    auvsim.simulate(sc)  # compile / load the kernels
    ratios, walls, sums = [], [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = auvsim.simulate(sc)
        wall = time.perf_counter() - t0
        steps = float(res.trajectory.trimmed().step_time_s.sum())
        walls.append(wall)
        sums.append(steps)
        ratios.append(wall / steps)
    n = res.trajectory.n
    print(
        f"case of {n} steps (fig. 5, LTV, 250 s), median of {repeat}: "
        f"whole case {statistics.median(walls) * 1e3:.1f} ms, "
        f"sum of its steps {statistics.median(sums) * 1e3:.1f} ms, ratio {statistics.median(ratios):.3f} "
        f"(all: {', '.join(f'{r:.3f}' for r in ratios)}; target <= 1.2)"
    )


def _spec(cases: int):
    seeds = max(1, cases // 40)
    spec = load_sweep(FIG5, "-40:155:5", [], seeds)  # 40 offsets x seeds
    return spec, 40 * seeds


def _executor(kind: str, workers: int):
    if kind == "local":
        return LocalExecutor(workers), None
    from dask.distributed import LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    return DaskExecutor(cluster), cluster


def throughput(cases: int, workers: list[int], executors: list[str]) -> None:
    """Part 2: cases per second of a summary-only sweep, per executor and worker count."""
    spec, n = _spec(cases)
    warm, _ = _spec(40)
    rate = {}
    with tempfile.TemporaryDirectory() as tmp:
        for kind in executors:
            for w in workers:
                ex, cluster = _executor(kind, w)
                try:
                    run_sweep(warm, Path(tmp) / "warm.h5", ex, True, False, True, False)
                    t0 = time.perf_counter()
                    state = run_sweep(spec, Path(tmp) / f"{kind}-{w}.h5", ex, True, False, True, False)
                    wall = time.perf_counter() - t0
                finally:
                    if cluster is not None:
                        cluster.close()
                case_sum = sum(r.wall_time_s for r in state.rows.values())
                rate[kind, w] = len(state.rows) / wall
                print(
                    f"  {kind:5s} workers={w}: {len(state.rows)} cases in {wall:.1f} s = {rate[kind, w]:.2f} cases/s; "
                    f"sum of case times / workers = {case_sum / w:.1f} s (sweep / that = {wall / (case_sum / w):.2f})"
                )
            if (kind, 1) in rate and (kind, 2) in rate:
                print(f"  {kind}: speed-up 1 -> 2 workers = {rate[kind, 2] / rate[kind, 1]:.2f} (target >= 1.8)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=400)
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--executors", default="local,dask")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    for line in machine_lines():
        print(line)
    case_against_steps(args.repeat)
    print(f"summary-only sweep of fig. 5 ({_spec(args.cases)[1]} cases: 40 offsets x seeds):")
    throughput(args.cases, [int(x) for x in args.workers.split(",")], args.executors.split(","))


if __name__ == "__main__":
    main()
