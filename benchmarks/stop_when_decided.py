"""Runs that stop once decided (issue 36, item 3), earned: every case of the paper's fig. 3-7
sweeps (and of a 2-D map) run both ways, full and with ``simulation.stop_when_decided``, and the
verdicts compared case by case (the smooth/oscillating part included); with the cases, simulated
seconds and wall time of each way side by side.

    python benchmarks/stop_when_decided.py [--figs fig3,fig4,fig5,fig6,fig7] [--offsets -40:150:10]
                                           [--map] [--map-pitch -0.6,...,0.6] [--workers 2] [--repeat 1]
                                           [--json OUT]

Each sweep runs twice through the sweep's own driver and local pool (``run_sweep``,
``--summary-only``), once with ``--set simulation.stop_when_decided=false`` and once with
``=true``; the cases are paired by their offset (and pitch). Exit status 1 when a verdict differs.
``tests/test_tune.py::test_stopped_runs_give_the_full_runs_verdicts_on_the_paper_sweeps`` (marked
thorough) runs it.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_lines  # noqa: E402

from auvsim.app.sweep import LocalExecutor, load_sweep, run_sweep  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STOP = "simulation.stop_when_decided"


def paper(stem: str) -> Path:
    (hit,) = sorted((ROOT / "scenarios" / "paper").glob(f"{stem}*.yaml"))
    return hit


def one_way(path: Path, offsets: str, sets: list[str], stop: bool, workers: int, out: Path):
    spec = load_sweep(path, offsets, [*sets, f"{STOP}={'true' if stop else 'false'}"], None)
    t0 = time.perf_counter()
    state = run_sweep(spec, out, LocalExecutor(workers), True, False, True, False)
    wall = time.perf_counter() - t0
    keys = [k for k in spec.axes if k != STOP]
    cases = {}
    for r in state.rows.values():
        vals = tuple(v for k, v in zip(spec.axes, r.case.values) if k != STOP)
        s = r.summary or {}
        cases[vals] = (r.verdict, float(s.get("end_time_s", 0.0) or 0.0), str(s.get("end_detail", "")))
    return keys, cases, wall


def compare(name: str, path: Path, offsets: str, sets: list[str], workers: int, tmp: Path, repeat: int = 1) -> dict:
    """Both ways, ``repeat`` times in turn (full, stopped, full, ...): the verdicts of the first, the
    median wall times."""
    import statistics

    walls_full, walls_stop, fulls, stops = [], [], [], []
    for i in range(repeat):
        keys, f, w = one_way(path, offsets, sets, False, workers, tmp / f"{name}-full-{i}.h5")
        walls_full.append(w)
        fulls.append(f)
        _, st, w = one_way(path, offsets, sets, True, workers, tmp / f"{name}-stopped-{i}.h5")
        walls_stop.append(w)
        stops.append(st)
    full, stopped = fulls[0], stops[0]
    wall_full, wall_stop = statistics.median(walls_full), statistics.median(walls_stop)
    differ = [
        {"case": dict(zip(keys, k)), "full": full[k][0], "stopped": stopped[k][0], "stop": stopped[k][2]}
        for k in full
        if full[k][0] != stopped[k][0]
    ]
    return {
        "sweep": name,
        "scenario": str(path.relative_to(ROOT)),
        "offsets": offsets,
        "set": sets,
        "cases": len(full),
        "differ": differ,
        "simulated_full_s": sum(v[1] for v in full.values()),
        "simulated_stopped_s": sum(v[1] for v in stopped.values()),
        "stopped_early": sum(1 for k in stopped if stopped[k][2].startswith("stopped once decided")),
        "wall_full_s": wall_full,
        "wall_stopped_s": wall_stop,
        "verdicts": sorted({v[0] for v in full.values()}),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figs", default="fig3,fig4,fig5,fig6,fig7")
    ap.add_argument("--offsets", default="-40:150:10")
    ap.add_argument("--map", action="store_true", help="also fig. 3's 2-D map over the offset and the initial pitch")
    ap.add_argument("--map-offsets", default="-40:200:10")
    ap.add_argument("--map-pitch", default="-0.6,-0.4,-0.2,0,0.2,0.4,0.6")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--repeat", type=int, default=1, help="run each sweep both ways this many times (median wall)")
    a = ap.parse_args(argv)
    for line in machine_lines():
        print(line)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        jobs = [(f, paper(f), a.offsets, []) for f in a.figs.split(",") if f]
        if a.map:
            jobs.append(("fig3-map", paper("fig3"), a.map_offsets, [f"initial.pitch_rad={a.map_pitch}"]))
        for name, path, offs, sets in jobs:
            r = compare(name, path, offs, sets, a.workers, tmp, a.repeat)
            rows.append(r)
            print(
                f"{name}: {r['cases']} cases, verdicts {', '.join(r['verdicts'])}; differ {len(r['differ'])}; "
                f"simulated {r['simulated_full_s']:.0f} s full, {r['simulated_stopped_s']:.0f} s stopped "
                f"({r['simulated_full_s'] / max(r['simulated_stopped_s'], 1e-9):.2f}x, {r['stopped_early']} stopped "
                f"early); wall {r['wall_full_s']:.1f} s full, {r['wall_stopped_s']:.1f} s stopped",
                flush=True,
            )
            for dcase in r["differ"]:
                print(f"  DIFFERS {dcase}", flush=True)
    print(
        "\n| sweep | cases | verdicts that differ | simulated s, full | simulated s, stopped | factor | wall s, full "
        "| wall s, stopped | factor |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['sweep']} `{r['offsets']}`{' ' + ' '.join(r['set']) if r['set'] else ''} | {r['cases']} | "
            f"{len(r['differ'])} | {r['simulated_full_s']:.0f} | {r['simulated_stopped_s']:.0f} | "
            f"{r['simulated_full_s'] / max(r['simulated_stopped_s'], 1e-9):.2f} | {r['wall_full_s']:.1f} | "
            f"{r['wall_stopped_s']:.1f} | {r['wall_full_s'] / max(r['wall_stopped_s'], 1e-9):.2f} |"
        )
    if a.json is not None:
        a.json.write_text(json.dumps(rows, indent=1))
    return 1 if any(r["differ"] for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
