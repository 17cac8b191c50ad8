"""What a refined case costs against a grid case (issue 24, item 2: one worker pool for all rounds).

    python benchmarks/refine_cost.py [--workers 2] [--dask] [--repeats 3]

Fig. 3 (LTI) over offsets -40:200:10 with ``--refine``, ``--summary-only``, in this process: the
wall time of each case as its worker measured it (``wall_time_s``: a case that meets a new
worker pays that worker's start), for the grid's cases and the refined ones, among the cases
that converged (they run the whole 250 s; the diverging ones stop early, whatever the round);
and the sweep's wall time against the sum of its cases' times over the workers. ``--dask``:
the same on a local Dask cluster of ``--workers`` processes.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import h5py

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_lines  # noqa: E402

from auvsim.app.sweep import DaskExecutor, LocalExecutor, load_sweep, run_sweep  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper" / "fig3_lti_const_50m.yaml"


def one(executor, out: Path) -> dict:
    spec = load_sweep(SCENARIO, "-40:200:10", [], None)
    t0 = time.perf_counter()
    run_sweep(spec, out, executor, summary_only=True, resume=False, force=True, refine=True)
    wall = time.perf_counter() - t0
    with h5py.File(out, "r") as f:
        t = f["cases"][:]
    conv = [v.decode().startswith("converged") for v in t["verdict"]]
    grid = [w for w, r, c in zip(t["wall_time_s"], t["refined"], conv) if c and not r]
    ref = [w for w, r, c in zip(t["wall_time_s"], t["refined"], conv) if c and r]
    return {
        "wall": wall,
        "sum": float(t["wall_time_s"].sum()),
        "grid": grid,
        "refined": ref,
        "n": len(t),
        "n_ref": int(t["refined"].sum()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--dask", action="store_true")
    args = ap.parse_args()
    for line in machine_lines():
        print(line)
    cluster = None
    if args.dask:
        from dask.distributed import LocalCluster

        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True)
        print(f"Dask LocalCluster, {args.workers} worker processes")
    else:
        print(f"local workers: {args.workers}")
    print(
        "| repeat | cases (refined) | median converged grid case [s] | median converged refined case [s] | "
        "refined / grid | sweep wall [s] | sum of cases / workers [s] |"
    )
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            ex = DaskExecutor(cluster) if cluster is not None else LocalExecutor(args.workers)
            r = one(ex, Path(tmp) / f"s{i}.h5")
            g, f = statistics.median(r["grid"]), statistics.median(r["refined"]) if r["refined"] else float("nan")
            print(
                f"| {i + 1} | {r['n']} ({r['n_ref']}) | {g:.3f} | {f:.3f} | {f / g:.2f} | {r['wall']:.2f} | "
                f"{r['sum'] / args.workers:.2f} |",
                flush=True,
            )
    if cluster is not None:
        cluster.close()


if __name__ == "__main__":
    main()
