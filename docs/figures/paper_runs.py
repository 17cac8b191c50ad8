"""The six paper scenarios (scenarios/paper/, the paper's figs. 2-7 on the default vehicle) as
auvsim runs them today: docs/reproduction.md's "The six runs" table. The column "paper" is what
the paper reports (an input of the table, not a figure of the run); the rest is each run's
summary. About 5 s after the kernels are compiled.

    python docs/figures/paper_runs.py
"""

from __future__ import annotations

import math
from pathlib import Path

import auvsim

ROOT = Path(__file__).resolve().parents[2]
CASES = {  # scenario file -> (label, what the paper reports)
    "fig2_lti_const_20m": ("fig2 LTI const 20 m", "converges"),
    "fig3_lti_const_50m": ("fig3 LTI const 50 m", "fails"),
    "fig4_ltv_const_20m": ("fig4 LTV const 20 m", "converges"),
    "fig5_ltv_const_50m": ("fig5 LTV const 50 m", "converges, large input oscillations"),
    "fig6_ltv_sdw_50m": ("fig6 LTV state-dep. 50 m", "converges, no oscillation"),
    "fig7_ltv_sdw_100m": ("fig7 LTV state-dep. 100 m", "converges, no oscillation"),
}


def _f(v: float, fmt: str) -> str:
    return "-" if math.isnan(v) else format(v, fmt)


def main() -> None:
    print(
        "| case | paper | auvsim verdict | settling [s] | max abs beta [rad] | TV beta [rad] | oscillation, "
        "whole run [rad] | last 20 s | time at bound [s] | max abs theta [rad] | headed backward | "
        "min altitude [m] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for stem, (label, paper) in CASES.items():
        s = auvsim.simulate(auvsim.load_scenario(ROOT / "scenarios" / "paper" / f"{stem}.yaml")).summary
        verdict = s["verdict"]
        if verdict == "diverged":
            verdict += f" at {s['end_time_s']:.1f} s"
        back = f"yes ({s['backward_duration_s']:.1f} s)" if s["headed_backward"] == "yes" else "no"
        print(
            f"| {label} | {paper} | {verdict} | {_f(s['settling_time_s'], '.1f')} | {s['max_abs_beta_rad']:.3f} | "
            f"{s['tv_beta_rad']:.1f} | {s['oscillation_rad']:.2f} | {s['oscillation_steady_rad']:.2f} | "
            f"{s['time_at_bound_s']:.1f} | {s['max_abs_theta_rad']:.2f} | {back} | {s['min_altitude_m']:.1f} |"
        )


if __name__ == "__main__":
    main()
