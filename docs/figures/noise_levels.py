"""The noise levels of docs/reproduction.md's L = 3 noise finding: fig. 6's case (LTV,
state-dependent weight) on the default vehicle scaled by 3, from 50 and 100 m, with noise through
the floor (true state, seafloor.sigma_radps) or through the altimeter (flat floor, EKF with the
Euler or the RK4 model, sensors.altitude.std_m). Input oscillation over the whole run and over the
judged window (the last 20 s), with the verdict; about a minute.

    python docs/figures/noise_levels.py
"""

from __future__ import annotations

from pathlib import Path

import auvsim

FIG6 = Path(__file__).resolve().parents[2] / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml"
OFFSETS = (50.0, 100.0)
CASES = [
    (f"floor noise {s:g} rad/s, true state", {"estimator.kind": "truth", "seafloor.sigma_radps": s})
    for s in (1e-6, 1e-5, 3e-5, 1e-4, 5e-4)
]
CASES += [
    (
        f"altimeter noise {std:g} m, flat floor, EKF {d}",
        {"seafloor.model": "flat", "sensors.altitude.std_m": std, "estimator.discretisation": d},
    )
    for std in (0.0, 1e-4, 0.05)
    for d in ("euler", "rk4")
]


def rows() -> list[tuple[str, list[dict]]]:
    base = auvsim.load_scenario(FIG6)
    out = []
    for label, ch in CASES:
        out.append(
            (
                label,
                [
                    auvsim.simulate(
                        auvsim.variant(base, {"vehicle.length_scale": 3, "initial.offset_m": o, **ch})
                    ).summary
                    for o in OFFSETS
                ],
            )
        )
    return out


def main() -> None:
    print("| fig. 6's case at L = 3 | oscillation, whole run, 50 / 100 m | last 20 s | verdict, 50 / 100 m |")
    print("|---|---|---|---|")
    for label, (a, b) in rows():
        print(
            f"| {label} | {a['oscillation_rad']:.2f} / {b['oscillation_rad']:.2f} | "
            f"{a['oscillation_steady_rad']:.2f} / {b['oscillation_steady_rad']:.2f} | {a['verdict']} / {b['verdict']} |"
        )


if __name__ == "__main__":
    main()
