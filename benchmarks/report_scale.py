"""Time ``auvsim report`` on a large summary-only sweep (issue 12, family 8).

Builds a sweep file of N cases (default 20,000: 200 offsets x 100 values of a swept key)
through the real sweep driver with an executor that returns synthetic summaries at once
(the simulation is not what is measured), then times the report and counts scatter calls.

    PYTHONPATH=. python benchmarks/report_scale.py [N_CONFIGS] [N_OFFSETS]
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

import yaml


class FakeExecutor:
    """Synthetic results: converged near the origin, diverged far from it."""

    def run(self, payloads, on_result):
        from auvsim.sweep.store import ROW_FIGURES

        for p in payloads:
            off = p["data"]["initial"]["offset_m"]
            s = {f: 1.0 for f in ROW_FIGURES}
            s.update(verdict="converged" if abs(off) < 30 else "diverged", headed_backward="no", qp_failures=0)
            on_result({"key": p["key"], "summary": s, "trajectory": None, "error": "", "wall_time_s": 0.0,
                       "reference_altitude_m": 50.0, "beta_max_rad": 0.5})


def main(n_cfg: int = 100, n_off: int = 200) -> None:
    """Build the file, time the report, print the figures."""
    from unittest import mock

    import matplotlib.axes

    from auvsim.report import write_report
    from auvsim.sweep import load_sweep, run_sweep

    d = Path(tempfile.mkdtemp())
    sc = {"name": "scale", "duration_s": 4.0, "dt_s": 0.2, "seed": 1, "initial": {"offset_m": 5.0},
          "reference": {"altitude_m": 50.0}, "seafloor": {"model": "flat"},
          "controller": {"model": "lti", "horizon_steps": 10, "weights": {"mode": "constant"}}}
    (d / "s.yaml").write_text(yaml.safe_dump(sc))
    vals = ",".join(str(1.0 + i / 100) for i in range(n_cfg))
    spec = load_sweep(d / "s.yaml", f"-40:{-40 + 0.4 * (n_off - 1):g}:0.4", [f"cruise_speed_mps={vals}"], None)
    t0 = time.perf_counter()
    run_sweep(spec, d / "w.h5", FakeExecutor(), True, False, True, False)
    t_build = time.perf_counter() - t0
    calls = {"n": 0}
    real = matplotlib.axes.Axes.scatter

    def counting(self, *a, **k):
        calls["n"] += 1
        return real(self, *a, **k)

    with mock.patch.object(matplotlib.axes.Axes, "scatter", counting):
        t0 = time.perf_counter()
        write_report([d / "w.h5"], d / "rep", "md")
        t_report = time.perf_counter() - t0
    print(f"cases {n_cfg * n_off}: build {t_build:.1f} s, report {t_report:.1f} s, scatter calls {calls['n']}")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
