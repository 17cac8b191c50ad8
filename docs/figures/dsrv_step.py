"""Draw docs/figures/dsrv/dsrv_step.png: the NPS DSRV's open-loop response to the stern-plane
steps of Fossen's DSRV.py (20 deg until 30 s, 10 deg until 50 s, then 0), from ``auvsim run``
of scenarios/dsrv/step_response.yaml (the issue's scenario, the one of tests/test_dsrv.py).

    python docs/figures/dsrv_step.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import auvsim  # noqa: E402

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "dsrv" / "step_response.yaml"


def main() -> None:
    out = Path(__file__).resolve().parent / "dsrv" / "dsrv_step.png"
    with tempfile.TemporaryDirectory() as d:
        subprocess.run(
            [sys.executable, "-m", "auvsim", "run", str(SCENARIO), "-o", "step.h5", "-q"],
            cwd=d,
            check=True,
            stdout=subprocess.DEVNULL,
        )
        r = auvsim.open_run(Path(d) / "step.h5")
        t = r["time_s"].values
        st = r["plant_state"]
        z = r["plant_position_m"].sel(position="z").values
        rows = [
            ("stern plane [deg]", np.degrees(st.sel(state_var="delta").values)),
            ("pitch [deg]", np.degrees(st.sel(state_var="theta").values)),
            ("heave w [m/s]", st.sel(state_var="w").values),
            ("depth [m]", z[0] - z),
        ]
        r.close()
    fig, axes = plt.subplots(len(rows), 1, sharex=True, figsize=(7, 7))
    for ax, (label, v) in zip(axes, rows):
        ax.plot(t, v, lw=1.5)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_title("NPS DSRV, stern-plane steps 20 / 10 / 0 deg (open loop, U0 = 4.11 m/s)")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()
