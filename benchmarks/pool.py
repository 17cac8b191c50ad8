"""The local pool's start and its per-case overhead on a 13-case sweep (issue 34, item 1).

    python benchmarks/pool.py [--repeat 5] [--workers 2] [--duration 20]
    PYTHONPATH=/path/to/older/tree python benchmarks/pool.py     # another tree's pool, same numbers

Each try, in a fresh process (nothing of a pool yet, numba's cache warm):

* pool start: from ``LocalExecutor(workers)`` (and its ``prepare``, where it has one) to the
  first result of a one-case run of the fig2 scenario cut to one control period (workers started,
  the simulator imported and warmed, one tiny case run and sent back);
* per-case overhead: a 13-case ``run_sweep`` (fig2 cut to ``--duration`` s, ``--offsets 0:12:1``,
  summary only) on that now warm pool: its wall time less the cases' own time spread over the
  workers (the sum of the cases' ``wall_time_s`` / workers), per case; and the parent's CPU time
  per case over the same sweep.

Prints every try and the medians.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios/paper/fig2_lti_const_20m.yaml"

_ONE = r"""
import json, os, resource, sys, time
from pathlib import Path
import yaml
workers, duration, tmp = int(sys.argv[1]), float(sys.argv[2]), Path(sys.argv[3])
from auvsim.app.sweep import LocalExecutor, load_sweep, run_sweep
from auvsim.app.sweep.spec import case_data, expand
import auvsim.app.sweep.executors as ex_mod

data = yaml.safe_load(open(sys.argv[4]))
def spec_of(dur, offsets):
    d = dict(data, duration_s=dur)
    p = tmp / f"s{dur}.yaml"
    p.write_text(yaml.safe_dump(d))
    return load_sweep(p, offsets, [], None)

tiny = spec_of(float(data["dt_s"]) * 10, "0:0:1")
payloads = [{"key": c.key, "data": case_data(tiny, c), "source": tiny.source, "base_dir": str(tiny.base_dir),
             "summary_only": True} for c in expand(tiny)]
t0 = time.perf_counter()
ex = LocalExecutor(workers)
if hasattr(ex, "prepare"):
    ex.prepare()
first = []
ex.run(payloads, lambda r: first.append(time.perf_counter()))
start = first[0] - t0
spec = spec_of(duration, "0:12:1")
cpu0 = resource.getrusage(resource.RUSAGE_SELF)
t1 = time.perf_counter()
state = run_sweep(spec, tmp / "o.h5", ex, summary_only=True, resume=False, force=True, refine=False)
wall = time.perf_counter() - t1
cpu1 = resource.getrusage(resource.RUSAGE_SELF)
n = len(state.rows)
own = sum(r.wall_time_s for r in state.rows.values())
print(json.dumps({"start_s": start, "n": n, "wall_s": wall, "own_s": own,
                  "overhead_ms": 1e3 * (wall - own / workers) / n,
                  "parent_cpu_ms": 1e3 * ((cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)) / n}))
"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _machine import machine_lines

    import auvsim

    for line in machine_lines():
        print(line)
    print(f"auvsim from {Path(auvsim.__file__).parent}; load {os.getloadavg()[0]:.2f}")
    rows = []
    for i in range(args.repeat):
        with tempfile.TemporaryDirectory() as d:
            out = subprocess.run(
                [sys.executable, "-c", _ONE, str(args.workers), str(args.duration), d, str(SCENARIO)],
                capture_output=True,
                text=True,
                check=True,
                cwd=d,
            ).stdout
        r = json.loads(out.strip().splitlines()[-1])
        rows.append(r)
        print(
            f"try {i + 1}: pool start {r['start_s']:.2f} s; 13 cases in {r['wall_s']:.2f} s (their own time "
            f"{r['own_s']:.2f} s on {args.workers} workers): overhead {r['overhead_ms']:.1f} ms a case, parent CPU "
            f"{r['parent_cpu_ms']:.1f} ms a case",
            flush=True,
        )
    med = {k: statistics.median(r[k] for r in rows) for k in ("start_s", "overhead_ms", "parent_cpu_ms")}
    print(
        f"median of {args.repeat}: pool start {med['start_s']:.2f} s; overhead {med['overhead_ms']:.1f} ms a case; "
        f"parent CPU {med['parent_cpu_ms']:.1f} ms a case; load {os.getloadavg()[0]:.2f}"
    )


if __name__ == "__main__":
    main()
