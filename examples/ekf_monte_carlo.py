"""Monte Carlo of the EKF: the NEES averaged over seeds with its 95 % band, one figure.
The initial estimate is drawn from the initial covariance (``estimator.initial_estimate:
sampled``); the band for the average of N seeds of a 6-state NEES is chi2.ppf([0.025, 0.975], 6N)/N.
Uses only the public API of auvsim.

    python examples/ekf_monte_carlo.py [--duration-s 250] [--seeds 20] [--workers 2] [--out results/ekf_mc]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import auvsim

BASE = Path(__file__).resolve().parents[1] / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml"


def main(argv=None):
    """Run the Monte Carlo; write ekf_monte_carlo.png into --out."""
    from scipy.stats import chi2

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=250.0, help="simulated time per run [s]")
    ap.add_argument("--seeds", type=int, default=20, help="Monte Carlo repetitions")
    ap.add_argument("--workers", type=int, default=None, help="worker processes [default: cores]")
    ap.add_argument("--scenario", type=Path, default=BASE, help="base scenario file")
    ap.add_argument("--out", type=Path, default=Path("results/ekf_mc"), help="output folder")
    a = ap.parse_args(argv)
    sc = auvsim.load_scenario(a.scenario).variant({"duration_s": a.duration_s, "estimator.initial_estimate": "sampled"})
    a.out.mkdir(parents=True, exist_ok=True)
    cases = auvsim.run_sweep(sc, seeds=a.seeds, workers=a.workers, output=a.out / "ekf_mc.h5", overwrite=True)
    _, data = auvsim.open_sweep(cases.attrs["path"])
    runs = [data[k] for k in data]
    n_min = min(ds.sizes["time_s"] for ds in runs)  # a diverged run stops early
    nees = np.stack([ds["estimate_nees"].values[:n_min] for ds in runs])
    t = runs[0]["time_s"].values[:n_min]
    n = nees.shape[0]
    mean = np.nanmean(nees, axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], 6 * n) / n
    inside = float(np.mean((mean >= lo) & (mean <= hi)))
    print(f"{n} seeds; 95 % band of the mean NEES {lo:.2f}-{hi:.2f}; share of steps inside {inside:.2f}")
    print(
        f"nees_mean_transient per seed: median {cases['nees_mean_transient'].median():.3g}; "
        f"nees_mean_cruise: median {cases['nees_mean_cruise'].median():.3g}"
    )
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.5), constrained_layout=True)
    ax.fill_between(t, lo, hi, color="tab:green", alpha=0.25, label=f"95 % band ({n} seeds)")
    ax.plot(t, mean, lw=1, label="mean NEES")
    ax.set(
        yscale="log",
        xlabel="time [s]",
        ylabel="NEES (6 states)",
        title=f"EKF consistency, {sc.name}: {inside:.0%} of steps inside the band",
    )
    ax.legend()
    fig.savefig(a.out / "ekf_monte_carlo.png", dpi=110)
    print(f"wrote {a.out / 'ekf_monte_carlo.png'}")


if __name__ == "__main__":
    main()
