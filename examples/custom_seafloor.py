"""A custom sea-floor profile from a numpy array: written as a CSV (distance_m, height_m) and
used as ``seafloor: {model: profile, csv: ...}``; one figure of the vehicle over the floor.
Uses only the public API of auvsim.

    python examples/custom_seafloor.py [--duration-s 250] [--out results/custom_floor]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import auvsim


def floor_profile(length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A floor along track: a gentle slope, a ridge and small ripples (heights in m, up)."""
    x = np.linspace(0.0, length_m, 401)
    h = -0.05 * x + 15.0 * np.exp(-(((x - 0.4 * length_m) / 40.0) ** 2)) + 1.5 * np.sin(2 * np.pi * x / 35.0)
    return x, h


def main(argv=None):
    """Write the CSV, run the scenario, write custom_seafloor.h5 and custom_seafloor.png into --out."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=250.0, help="simulated time [s]")
    ap.add_argument("--out", type=Path, default=Path("results/custom_floor"), help="output folder")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    x, h = floor_profile(1.5 * a.duration_s + 100.0)  # beyond the distance covered at 1.5 m/s
    np.savetxt(a.out / "floor.csv", np.column_stack([x, h]), delimiter=",", header="distance_m,height_m", comments="")
    sc = auvsim.make_scenario(
        {
            "name": "custom-floor",
            "duration_s": a.duration_s,
            "dt_s": 0.2,
            "seed": 3,
            "initial": {"offset_m": 10.0},
            "reference": {"altitude_m": 30.0},
            "seafloor": {"model": "profile", "csv": "floor.csv"},
            "controller": {
                "model": "ltv",
                "horizon_steps": 30,
                "weights": {"mode": "state_dependent", "Pc": 150, "Rc": 10, "a": 0.2, "b": 5},
            },
        },
        base_dir=a.out,
        source="custom_seafloor.py",
    )
    result = auvsim.simulate(sc)
    result.save(a.out / "custom_seafloor.h5", overwrite=True)
    ds = auvsim.open_run(a.out / "custom_seafloor.h5")
    print(
        f"verdict: {result.summary['verdict']}; settling time {result.summary['settling_time_s']:.1f} s; "
        f"min altitude {result.summary['min_altitude_m']:.2f} m"
    )
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos = ds["plant_position_m"]
    fig, ax = plt.subplots(figsize=(8, 3.5), constrained_layout=True)
    ax.plot(pos.sel(position="x"), pos.sel(position="z"), label="vehicle")
    ax.plot(pos.sel(position="x"), ds["seafloor_height_m"] + 30.0, "--", label="reference (30 m above)")
    ax.fill_between(
        pos.sel(position="x"),
        ds["seafloor_height_m"],
        float(ds["seafloor_height_m"].min()) - 5,
        color="tan",
        alpha=0.5,
        label="sea floor",
    )
    ax.set(xlabel="distance along track x [m]", ylabel="height z [m]", title="following a custom profile")
    ax.legend(loc="best")
    fig.savefig(a.out / "custom_seafloor.png", dpi=110)
    print(f"wrote {a.out / 'custom_seafloor.png'}")


if __name__ == "__main__":
    main()
