"""The sweep parent's CPU per summary-only case, and the 2-worker speed-up of many short cases.

    python benchmarks/parent_cpu.py [--cases 2000] [--sweep-cases 400] [--duration-s 25] [--repeat 3]

1. The parent's own work per finished case, without the workers: a few real short cases are
   run once (``auvsim.app.sweep.executors.run_case``), then their results are fed, under many
   distinct case keys, through what the parent does with each result (``make_row`` and
   ``SweepFile.add``: the journal and the output), timed with ``time.process_time``; the
   closing of the output (the last rows, the marker) is timed apart. Issue 24, item 3: at
   most 3 ms a case.
2. End to end: a summary-only sweep of ``--sweep-cases`` cases of ``--duration-s`` seconds
   (fig. 5's scenario, offsets x ``controller.model`` x ``controller.weights.mode``) with 1
   and 2 local workers, in this process (``run_sweep``; the parent's CPU is this process's
   ``process_time``, the workers' is not in it), the median wall time of ``--repeat`` runs,
   and the speed-up: the median of the ratios of the runs made one after the other (1, 2, 1,
   2, ...), so that a drift of the machine's speed over the benchmark (seen here: 15 % in a
   minute) falls on both alike.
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

from auvsim.app.sweep import LocalExecutor, SweepFile, case_data, expand, load_sweep, make_row, run_sweep  # noqa: E402
from auvsim.app.sweep.executors import run_case  # noqa: E402
from auvsim.app.sweep.spec import Case  # noqa: E402
from auvsim.app.sweep.store import row_dtype  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SETS = ["controller.model=lti,ltv", "controller.weights.mode=constant,state_dependent"]


def sweep_spec(scenario: str, n_cases: int, duration_s: float):
    """fig. 5's sweep with ``n_cases`` cases (a quarter of them per controller configuration)."""
    n_off = max(1, n_cases // 4)
    return load_sweep(Path(scenario), f"0:{n_off - 1}:1", SETS + [f"duration_s={duration_s:g}"], None)


def parent_cpu(spec, n: int, tmp: Path) -> dict:
    """Per case CPU (ms) of ``make_row`` + ``SweepFile.add`` over ``n`` distinct keys, and of the close."""
    grid = expand(spec)
    recorded = []
    for c in grid[:8]:  # a handful of real results (each configuration twice)
        payload = {
            "key": c.key,
            "data": case_data(spec, c),
            "source": spec.source,
            "base_dir": str(spec.base_dir),
            "summary_only": True,
        }
        recorded.append((c, run_case(payload)))
    dtype = row_dtype(spec, {k: list(v) for k, v in spec.axes.items()})
    attrs = {
        "auvsim_version": "bench",
        "schema_version": 1,
        "scenario_yaml": spec.text,
        "sweep_spec": spec.to_json(),
        "summary_only": True,
    }
    out = tmp / "parent.h5"
    sf = SweepFile(out, spec, True, attrs, dtype)
    sf.create()
    per = []
    t_all = time.process_time()
    for i in range(n):
        c0, r0 = recorded[i % len(recorded)]
        key = f"c{i:016x}"
        case = Case(key, c0.values, c0.rep, c0.seed)
        result = dict(r0, key=key)
        t0 = time.process_time()
        row = make_row(dtype, spec, case, result)
        sf.add(row, result)
        per.append(time.process_time() - t0)
    t_add = time.process_time() - t_all
    t0 = time.process_time()
    sf.close(True)
    t_close = time.process_time() - t0
    per.sort()
    return {
        "mean_ms": 1e3 * (t_add + t_close) / n,
        "add_mean_ms": 1e3 * t_add / n,
        "median_ms": 1e3 * per[len(per) // 2],
        "p95_ms": 1e3 * per[int(0.95 * len(per))],
        "close_ms": 1e3 * t_close,
        "case_s": statistics.median(r["wall_time_s"] for _, r in recorded),
    }


def end_to_end(spec, workers: int, tmp: Path) -> tuple[float, float, float]:
    """Wall time and this process's (the parent's) CPU of one in-process summary-only sweep, and the
    sum of its cases' own wall times divided by the workers (what the sweep would take if the parent
    cost nothing)."""
    out = tmp / f"e2e-{workers}.h5"
    w0, c0 = time.perf_counter(), time.process_time()
    state = run_sweep(spec, out, LocalExecutor(workers), summary_only=True, resume=False, force=True, refine=False)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return wall, cpu, sum(r.wall_time_s for r in state.rows.values()) / workers


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios/paper/fig5_ltv_const_50m.yaml"))
    ap.add_argument("--cases", type=int, default=2000, help="distinct keys fed to SweepFile.add")
    ap.add_argument("--sweep-cases", type=int, default=400)
    ap.add_argument("--duration-s", type=float, default=25.0)
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-sweep", action="store_true", help="only the parent's CPU per case")
    args = ap.parse_args()
    for line in machine_lines():
        print(line)
    spec = sweep_spec(args.scenario, args.sweep_cases, args.duration_s)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        p = parent_cpu(spec, args.cases, tmp)
        print(
            f"parent CPU per summary-only case (make_row + SweepFile.add, {args.cases} keys; the close shared out): "
            f"{p['mean_ms']:.2f} ms (add: mean {p['add_mean_ms']:.2f}, median {p['median_ms']:.2f}, "
            f"p95 {p['p95_ms']:.2f} ms; close {p['close_ms']:.1f} ms); a case's own wall time "
            f"{1e3 * p['case_s']:.1f} ms"
        )
        if args.skip_sweep:
            return
        n = len(expand(spec))
        print(
            f"end to end: in-process run_sweep, {n} summary-only cases of {args.duration_s:g} s "
            f"(median of {args.repeat}; the pool's start included):"
        )
        walls = {}
        workers = [int(x) for x in args.workers.split(",")]
        end_to_end(spec, workers[0], tmp)  # warm: the forkserver's imports, numba's cache
        interleaved = [{w: end_to_end(spec, w, tmp) for w in workers} for _ in range(args.repeat)]
        for w in workers:
            runs = [r[w] for r in interleaved]
            wall = statistics.median(r[0] for r in runs)
            cpu = statistics.median(r[1] for r in runs)
            bound = statistics.median(r[2] for r in runs)
            walls[w] = wall
            print(
                f"  workers={w}: {wall:.2f} s = {n / wall:.0f} cases/s; parent CPU {cpu:.2f} s = "
                f"{1e3 * cpu / n:.2f} ms a case; cases' own wall times / workers {bound:.2f} s (sweep / that = "
                f"{wall / bound:.2f}) (all walls: {', '.join(f'{r[0]:.2f}' for r in runs)})"
            )
        if 1 in walls and 2 in walls:
            ratios = sorted(r[1][0] / r[2][0] for r in interleaved)
            print(
                f"speed-up 1 -> 2 workers: {statistics.median(ratios):.2f} (median of the {len(ratios)} pairs; "
                f"all: {', '.join(f'{x:.2f}' for x in ratios)}; ratio of the medians {walls[1] / walls[2]:.2f})"
            )


if __name__ == "__main__":
    main()
