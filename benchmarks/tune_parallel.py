"""Trials side by side (issue 36, item 2): the wall time of a small ``auvsim tune`` study with its
trials one after another (a batch of 1, as before trials ran side by side) and a batch at a time
(the default: NSGA-II's population), on the same local pool.

    python benchmarks/tune_parallel.py [--scenario paper/fig7] [--trials 8] [--offsets -40:400:40]
                                       [--resolution 4] [--workers 2] [--repeat 1]

Each way runs the study through :func:`auvsim.app.tune.trials.run_tune` in this process on a
``LocalExecutor(workers)`` started anew (its start is in the wall time, as in the command); the
batch of the serial way is set by standing in for :func:`auvsim.app.tune.study.batch_of`. The two
ways ask different trials after the first batch (the history at each ask differs), so the table
gives each way's cases and simulated seconds beside its wall time. With ``--repeat N`` the ways
run in turn N times and the table gives the median wall time.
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

from auvsim.app.builtin import resolve  # noqa: E402
from auvsim.app.sweep import LocalExecutor  # noqa: E402
from auvsim.app.tune import study as ts  # noqa: E402
from auvsim.app.tune import trials as tt  # noqa: E402
from auvsim.app.tune.spec import load_tune  # noqa: E402


def one_way(spec, batch: int | None, workers: int, out: Path) -> dict:
    real = ts.batch_of
    if batch is not None:
        ts.batch_of = lambda spec: batch
    try:
        t0 = time.perf_counter()
        counts = tt.run_tune(spec, out, LocalExecutor(workers), False, True)
        wall = time.perf_counter() - t0
    finally:
        ts.batch_of = real
    trials = ts.load_study(out).get_trials(deepcopy=False)
    return {
        "batch": batch if batch is not None else real(spec),
        "trials": counts["total"],
        "failed": counts["failed"],
        "cases": sum(int(t.user_attrs.get("cases", 0)) for t in trials),
        "simulated_s": sum(float(t.user_attrs.get("simulated_s", 0.0)) for t in trials),
        "wall_s": wall,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper/fig7")
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--offsets", default="-40:400:40")
    ap.add_argument("--resolution", type=float, default=4.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1)
    a = ap.parse_args(argv)
    spec = load_tune(resolve(a.scenario), [], None, a.offsets, a.resolution, a.trials, 0, None)
    runs: dict[str, list[dict]] = {"one after another": [], "side by side": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(a.repeat):
            for name, batch in (("one after another", 1), ("side by side", None)):
                runs[name].append(one_way(spec, batch, a.workers, Path(tmp) / f"{i}-{batch}.db"))
    for line in machine_lines():
        print(line)
    print(
        f"auvsim tune {a.scenario} --trials {a.trials} --offsets {a.offsets} --resolution {a.resolution:g} "
        f"--workers {a.workers}, each way {a.repeat} time(s), in turn"
    )
    print("| trials | batch | trials (failed) | cases | simulated s | wall s | cases/s |")
    print("|---|---|---|---|---|---|---|")
    walls = {}
    for name, rs in runs.items():
        r = rs[0]
        wall = statistics.median(x["wall_s"] for x in rs)
        walls[name] = wall
        print(
            f"| {name} | {r['batch']} | {r['trials']} ({r['failed']}) | {r['cases']} | {r['simulated_s']:.0f} | "
            f"{wall:.1f} | {r['cases'] / wall:.2f} |"
        )
    for name, rs in runs.items():
        each = ", ".join(f"{x['wall_s']:.1f}" for x in rs)
        print(f"{name}: wall s of each run, in turn: {each}")
    print(f"side by side / one after another, wall: {walls['side by side'] / walls['one after another']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
