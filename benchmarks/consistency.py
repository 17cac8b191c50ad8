"""Monte Carlo consistency of the EKF on the paper scenarios, both discretisations.

    python benchmarks/consistency.py [--seeds 10] [--duration-s 250] [--scenarios fig2,fig6]

For each paper scenario and each ``estimator.discretisation`` (euler: the paper's eqs. 20-21;
rk4: the plant's sub-steps), runs ``--seeds`` seeds with the initial estimate drawn from the
initial covariance (``estimator.initial_estimate: sampled``) against the real plant, averages
the per-step NEES over the seeds, and prints its mean in the transient (t < 60 s) and in cruise,
with the 95 % band for an average of that many seeds (chi2(6 N) / N), and the same for the
NEES of the states that carry noise with their full covariance block (``estimate/nees_noise_states``:
theta, kappa, x_f on the default vehicle; band chi2(3 N) / N).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml
from scipy.stats import chi2

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from auvsim.loop.simulate import simulate  # noqa: E402
from auvsim.loop.system import build  # noqa: E402
from auvsim.scenario import scenario_from_dict  # noqa: E402


def mc(path: Path, disc: str, seeds: int, duration: float):
    base = yaml.safe_load(path.read_text())
    base["duration_s"] = min(duration, base.get("duration_s", 250))
    nees, noisy = [], []
    for s in range(seeds):
        d = dict(base, seed=1000 + s, estimator={"kind": "ekf", "discretisation": disc, "initial_estimate": "sampled"})
        tr = simulate(build(scenario_from_dict(d, str(path))))
        nees.append(tr.nees)
        noisy.append(tr.nees_noise_states)  # the states that carry noise, their full covariance block
    n = min(len(a) for a in nees)  # a diverged run ends early
    t = tr.time_s[:n] if len(tr.time_s) >= n else np.arange(n) * base.get("dt_s", 0.2)
    a = np.nanmean(np.array([x[:n] for x in nees]), axis=0)
    b = np.nanmean(np.array([x[:n] for x in noisy]), axis=0)
    return {
        w: (float(np.nanmean(a[sel])), float(np.nanmean(b[sel])))
        for w, sel in (("transient", t < 60), ("cruise", t >= 60))
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--duration-s", type=float, default=250.0)
    ap.add_argument("--scenarios", default="fig2,fig3,fig4,fig5,fig6,fig7")
    a = ap.parse_args()
    n = a.seeds
    b6, b3 = chi2.ppf([0.025, 0.975], 6 * n) / n, chi2.ppf([0.025, 0.975], 3 * n) / n
    print(
        f"{n} seeds; 95 % band of the average: 6 states [{b6[0]:.2f}, {b6[1]:.2f}], "
        f"theta+kappa+x_f [{b3[0]:.2f}, {b3[1]:.2f}]"
    )
    print(
        f"{'scenario':22s} {'filter':6s} {'NEES6 transient':>16s} {'NEES6 cruise':>13s} {'NEES3 transient':>16s} "
        f"{'NEES3 cruise':>13s}"
    )
    for stem in a.scenarios.split(","):
        path = next((ROOT / "scenarios" / "paper").glob(f"{stem}_*.yaml"))
        for disc in ("euler", "rk4"):
            r = mc(path, disc, n, a.duration_s)
            print(
                f"{path.stem:22s} {disc:6s} {r['transient'][0]:16.3g} {r['cruise'][0]:13.3g} "
                f"{r['transient'][1]:16.3g} {r['cruise'][1]:13.3g}",
                flush=True,
            )


if __name__ == "__main__":
    main()
