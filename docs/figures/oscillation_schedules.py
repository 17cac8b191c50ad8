"""The open-loop rudder schedules of issue 33 and what the summary says of them (docs/model.md's table).

Each schedule is a square wave written with one ``[t, beta]`` pair per switch, on the default
vehicle with the true state and a flat floor, 100 s at dt 0.2 s (and the +-26.4 mrad chatter over
50 s and 100 s, the run-length check). Prints a Markdown table; a few seconds.

    python docs/figures/oscillation_schedules.py
"""

from __future__ import annotations

import numpy as np

import auvsim

DT = 0.2
# (label, amplitude [rad], hold [steps], duration [s])
SCHEDULES = [
    ("+-0.5 rad, each value held 2 steps (0.8 s period)", 0.5, 2, 100),
    ("+-0.5 rad, held 3 steps", 0.5, 3, 100),
    ("+-0.1 rad, held 5 steps (2 s period)", 0.1, 5, 100),
    ("+-0.2 rad, switching every step", 0.2, 1, 100),
    ("+-26.4 mrad, switching every step, 50 s", 0.0264, 1, 50),
    ("+-26.4 mrad, switching every step, 100 s", 0.0264, 1, 100),
]
KEYS = ("oscillation_rad", "oscillation_steady_rad", "time_at_bound_s", "verdict")


def scenario(amplitude: float, hold: int, duration: float) -> dict:
    n = round(duration / DT)
    steps = [[round(k * DT, 10), amplitude if (k // hold) % 2 == 0 else -amplitude] for k in range(0, n, hold)]
    return {
        "name": "square-wave",
        "duration_s": duration,
        "dt_s": DT,
        "seed": 0,
        "initial": {"offset_m": 0.0},
        "reference": {"altitude_m": 50.0},
        "seafloor": {"model": "flat"},
        "estimator": {"kind": "truth"},
        "controller": {"model": "open_loop", "steps": steps},
    }


def oscillation_before_issue_33(beta: np.ndarray, beta_max: float) -> float:
    """The measure this replaced (auvsim at 9143524, issue 22): over every reversal of consecutive
    moves, the smaller move's excess over 10 % of beta_max, summed."""
    b = beta[np.isfinite(beta)]
    if b.size < 3:
        return 0.0
    d = np.diff(b)
    m = np.minimum(np.abs(d[:-1]), np.abs(d[1:])) - 0.1 * beta_max
    return float(np.sum(m[(d[:-1] * d[1:] < 0) & (m > 0.0)]))


def rows() -> list[tuple[str, dict]]:
    """(label, summary) of every schedule."""
    out = []
    for label, amp, hold, dur in SCHEDULES:
        res = auvsim.simulate(auvsim.make_scenario(scenario(amp, hold, dur)))
        s = dict(res.summary)
        s["max_abs_error_m"] = float(np.max(np.abs(res.trajectory.state[:, 4])))
        s["before"] = oscillation_before_issue_33(res.trajectory.beta_rad, 0.5)
        s["verdict_before"] = s["verdict"].removesuffix(", oscillating")
        if s["verdict_before"] == "converged" and s["before"] > 1.0:
            s["verdict_before"] = "converged, oscillating"
        out.append((label, s))
    return out


def main() -> None:
    print(
        "| rudder schedule | before (9143524) | verdict before | `oscillation_rad` | `oscillation_steady_rad` "
        "(last 20 s) | verdict | time at the bound | max tracking error |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for label, s in rows():
        print(
            f"| {label} | {s['before']:.2f} | {s['verdict_before']} | {s['oscillation_rad']:.2f} | "
            f"{s['oscillation_steady_rad']:.2f} | {s['verdict']} | {s['time_at_bound_s']:.0f} s | "
            f"{s['max_abs_error_m']:.2f} m |"
        )


if __name__ == "__main__":
    main()
