"""Where the test suite's CPU goes, test by test: a pytest plugin that logs each test's own CPU and
its children's (``getrusage``: the processes it started and waited for, with theirs), and the
script that sums the logs by file and lists the dearest tests.

    PYTHONPATH=benchmarks SUITE_CPU_LOG=/tmp/suite-cpu python -m pytest -p suite_cpu
    python benchmarks/suite_cpu.py /tmp/suite-cpu [--files 20] [--tests 30]

Each pytest process (every xdist worker) appends one JSON line per test to a file of its own in
``SUITE_CPU_LOG``. A process a test started but did not wait for (killed and left to init, or a
pool's worker ended by the pool without a wait by the test's process) is not counted.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import resource
import time
from pathlib import Path


def _cpu() -> tuple[float, float]:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, kids.ru_utime + kids.ru_stime


_LOG = None

try:
    import pytest
except ImportError:  # pragma: no cover - the summing script needs no pytest
    pytest = None

if pytest is not None:

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_protocol(item, nextitem):
        global _LOG
        folder = os.environ.get("SUITE_CPU_LOG")
        if not folder:
            return (yield)
        if _LOG is None:
            Path(folder).mkdir(parents=True, exist_ok=True)
            _LOG = open(Path(folder) / f"cpu-{os.getpid()}.jsonl", "a", encoding="utf-8")  # noqa: SIM115
        own0, kids0 = _cpu()
        t0 = time.monotonic()
        try:
            return (yield)
        finally:
            own1, kids1 = _cpu()
            rec = {"id": item.nodeid, "own": own1 - own0, "kids": kids1 - kids0, "wall": time.monotonic() - t0}
            _LOG.write(json.dumps(rec) + "\n")
            _LOG.flush()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--files", type=int, default=20)
    ap.add_argument("--tests", type=int, default=30)
    args = ap.parse_args()
    rows = [json.loads(line) for f in sorted(args.folder.glob("cpu-*.jsonl")) for line in f.open(encoding="utf-8")]
    own, kids = sum(r["own"] for r in rows), sum(r["kids"] for r in rows)
    print(f"{len(rows)} tests: {own + kids:.0f} CPU s ({own:.0f} s in the pytest processes, {kids:.0f} s in children)")
    by_file = collections.defaultdict(lambda: [0, 0.0, 0.0])
    for r in rows:
        b = by_file[r["id"].split("::")[0]]
        b[0] += 1
        b[1] += r["own"]
        b[2] += r["kids"]
    print(f"\n{'file':48s} {'tests':>5s} {'own':>7s} {'children':>9s}")
    for name, (n, o, k) in sorted(by_file.items(), key=lambda kv: -(kv[1][1] + kv[1][2]))[: args.files]:
        print(f"{name:48s} {n:5d} {o:7.1f} {k:9.1f}")
    print(f"\n{'CPU s':>6s}  test")
    for r in sorted(rows, key=lambda r: -(r["own"] + r["kids"]))[: args.tests]:
        print(f"{r['own'] + r['kids']:6.1f}  {r['id']}")


if __name__ == "__main__":
    main()
