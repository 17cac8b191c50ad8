"""Time ``auvsim report`` on a large summary-only sweep (issue 12, families 8 and 9).

Builds a sweep file of N cases (default 20,000: 200 offsets x 100 values of a swept key)
through the real sweep driver with an executor that returns synthetic summaries at once
(the simulation is not what is measured; the build takes minutes), then times the report
in this process (counting scatter calls and per-case group opens) and as the command
``auvsim report`` in a child process (wall time and peak memory, as a user sees them).

    PYTHONPATH=. python benchmarks/report_scale.py [N_CONFIGS] [N_OFFSETS] [--file SWEEP.h5]

``--file``: report an existing sweep file instead of building one (a built file stays in
the temporary folder whose name is printed).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import yaml


class FakeExecutor:
    """Synthetic results: converged near the origin, diverged far from it."""

    def run(self, payloads, on_result):
        from auvsim.app.sweep.store import ROW_FIGURES

        for p in payloads:
            off = p["data"]["initial"]["offset_m"]
            s = {f: 1.0 for f in ROW_FIGURES}
            s.update(verdict="converged" if abs(off) < 30 else "diverged", headed_backward="no", qp_failures=0)
            on_result(
                {
                    "key": p["key"],
                    "summary": s,
                    "trajectory": None,
                    "error": "",
                    "wall_time_s": 0.0,
                    "reference_altitude_m": 50.0,
                    "beta_max_rad": 0.5,
                }
            )


def build(d: Path, n_cfg: int, n_off: int) -> tuple[Path, float]:
    """The sweep file of ``n_cfg`` x ``n_off`` cases in ``d`` and the seconds its build took."""
    from auvsim.app.sweep import load_sweep, run_sweep

    sc = {
        "name": "scale",
        "duration_s": 4.0,
        "dt_s": 0.2,
        "seed": 1,
        "initial": {"offset_m": 5.0},
        "reference": {"altitude_m": 50.0},
        "seafloor": {"model": "flat"},
        "controller": {"model": "lti", "horizon_steps": 10, "weights": {"mode": "constant"}},
    }
    (d / "s.yaml").write_text(yaml.safe_dump(sc))
    vals = ",".join(str(1.0 + i / 100) for i in range(n_cfg))
    spec = load_sweep(d / "s.yaml", f"-40:{-40 + 0.4 * (n_off - 1):g}:0.4", [f"cruise_speed_mps={vals}"], None)
    t0 = time.perf_counter()
    run_sweep(spec, d / "w.h5", FakeExecutor(), True, False, True, False)
    return d / "w.h5", time.perf_counter() - t0


def main(n_cfg: int = 100, n_off: int = 200, file: str | None = None) -> None:
    """Build the file (or take ``file``), time the report, print the figures."""
    import os
    import subprocess
    from unittest import mock

    import h5py
    import matplotlib.axes

    from auvsim.app.report import write_report

    d = Path(tempfile.mkdtemp())
    if file is None:
        h5, t_build = build(d, n_cfg, n_off)
        built = f"build {t_build:.1f} s ({h5}), "
    else:
        h5, built = Path(file), ""
    with h5py.File(h5, "r") as f:
        n_cases = f["cases"].shape[0]
    calls = {"scatter": 0, "case_groups": 0}
    real, real_open = matplotlib.axes.Axes.scatter, h5py.h5o.open

    def counting(self, *a, **k):
        calls["scatter"] += 1
        return real(self, *a, **k)

    def opening(loc, name, *a, **k):
        obj = real_open(loc, name, *a, **k)
        calls["case_groups"] += (h5py.h5i.get_name(obj) or b"").startswith(b"/cases_data/")
        return obj

    with mock.patch.object(matplotlib.axes.Axes, "scatter", counting), mock.patch.object(h5py.h5o, "open", opening):
        t0 = time.perf_counter()
        write_report([h5], d / "rep", "md")
        t_report = time.perf_counter() - t0
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "auvsim", "report", str(h5), "-o", str(d / "cli")],
        env=env,
        stdout=subprocess.DEVNULL,
        stdin=subprocess.DEVNULL,
    )
    # the peak memory of the report's process: its VmHWM, polled (the rusage of a child would
    # count the image of this process, which it was forked from before its exec)
    peak_kb = 0
    while proc.poll() is None:
        try:
            status = Path(f"/proc/{proc.pid}/status").read_text()
            peak_kb = max(peak_kb, int(status.split("VmHWM:")[1].split()[0]))
        except (OSError, IndexError, ValueError):
            pass
        time.sleep(0.02)
    t_cli = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"auvsim report failed (exit {proc.returncode})")
    peak_mb = peak_kb / 1024
    print(
        f"cases {n_cases}: {built}report {t_report:.1f} s in process (scatter calls {calls['scatter']}, "
        f"case groups opened {calls['case_groups']}); auvsim report (html) {t_cli:.1f} s, peak memory "
        f"{peak_mb:.0f} MB"
    )


if __name__ == "__main__":
    args = sys.argv[1:]
    path = None
    if "--file" in args:
        i = args.index("--file")
        path = args[i + 1]
        del args[i : i + 2]
    main(*(int(a) for a in args[:2]), file=path)
