"""Horizon-length study (the paper's fig. 6 case): settling time and control-step time against
the MPC horizon N, one figure. Uses only the public API of auvsim.

    python examples/horizon_study.py [--duration-s 250] [--horizons 10:60:5] [--out results/horizon]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

import auvsim

BASE = Path(__file__).resolve().parents[1] / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml"


def main(argv=None):
    """Run the study; write horizon_study.csv and horizon_study.png into --out."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=250.0, help="simulated time per run [s]")
    ap.add_argument("--horizons", default="10:60:5", help="START:STOP:STEP of N (STOP included)")
    ap.add_argument("--scenario", type=Path, default=BASE, help="base scenario file")
    ap.add_argument("--out", type=Path, default=Path("results/horizon"), help="output folder")
    a = ap.parse_args(argv)
    start, stop, step = (int(v) for v in a.horizons.split(":"))
    base = auvsim.load_scenario(a.scenario).variant({"duration_s": a.duration_s})
    rows = []
    for n in range(start, stop + 1, step):
        r = auvsim.simulate(base.variant({"controller.horizon_steps": n}))
        s = r.summary
        rows.append(
            {
                "N": n,
                "verdict": s["verdict"],
                "settling_time_s": s["settling_time_s"],
                "step_time_median_ms": s["step_time_median_ms"],
                "step_time_p95_ms": s["step_time_p95_ms"],
                "tv_beta_rad": s["tv_beta_rad"],
            }
        )
        print(
            f"N={n:3d}  {s['verdict']:24s} settling {s['settling_time_s']:8.1f} s  "
            f"step median {s['step_time_median_ms']:.3f} ms  p95 {s['step_time_p95_ms']:.3f} ms",
            flush=True,
        )
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "horizon_study.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = np.array([r["N"] for r in rows])
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True, constrained_layout=True)
    ax[0].plot(n, [r["settling_time_s"] for r in rows], "o-")
    ax[0].set(ylabel="settling time [s]", title=f"{base.name}: horizon length (NaN: not settled)")
    ax[1].plot(n, [r["step_time_median_ms"] for r in rows], "o-", label="median")
    ax[1].plot(n, [r["step_time_p95_ms"] for r in rows], "s--", label="p95")
    ax[1].set(xlabel="horizon N [steps]", ylabel="control step time [ms]")
    ax[1].legend()
    fig.savefig(a.out / "horizon_study.png", dpi=110)
    print(f"wrote {a.out / 'horizon_study.png'}")


if __name__ == "__main__":
    main()
