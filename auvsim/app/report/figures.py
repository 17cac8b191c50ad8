"""The report's drawing and the figures of runs: owns matplotlib (Agg backend, imported only
here), a figure as PNG bytes (:class:`Figure`, ``_png``), the report's colours, markers and line
styles, and the figures of runs: the paper's three-panel figure, the transient, pitch and
estimation error. The figures of sweeps are :mod:`.sweep_figures`."""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import numpy as np

from .read import RunData

VERDICT_COLOURS = {
    "converged": "#2ca02c",
    "converged, oscillating": "#bcbd22",
    "not converged": "#ff7f0e",
    "diverged": "#d62728",
    "collision": "#9467bd",
    "stalled": "#8c564b",
    "unreliable": "#e377c2",
    "error": "#000000",
}
PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]
FIGSIZE = (8.0, 7.5)
DPI = 110


@dataclass
class Figure:
    """A drawn figure: its file stem, title, caption and PNG bytes."""

    name: str
    title: str
    caption: str
    png: bytes


def _plt():
    from ...core import interrupt

    interrupt.check()  # each figure begins here: a signal ends the report between figures
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(
        {
            "font.size": 9,
            "axes.grid": True,
            "grid.alpha": 0.3,
            "legend.fontsize": 8,
            "axes.titlesize": 10,
            "figure.dpi": DPI,
        }
    )
    return plt


def _png(fig, tight: bool = True) -> bytes:
    """The figure as PNG bytes; ``tight`` false skips the extra drawing pass of a tight bounding
    box (large sweep figures: their constrained layout already fits them)."""
    import matplotlib.pyplot as plt

    from ...core import interrupt

    buf = io.BytesIO()
    try:
        interrupt.check()  # drawn, not yet rendered (the costly part): a signal ends the report here
        fig.savefig(buf, format="png", dpi=DPI, **({"bbox_inches": "tight"} if tight else {}))
    finally:
        plt.close(fig)
    return buf.getvalue()


# -- run figures ---------------------------------------------------------------------------------
MARKERS = ("o", "s", "^", "v", "D", "P")  # overlaid lines stay apart: a marker and a line style each
LINESTYLES = ("-", "--", ":", "-.")


def _legend_below(fig, ax, n: int) -> None:
    """The legend of ``ax`` below the figure's axes, never on the data (several runs overlaid)."""
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=min(4, max(1, n)))


def fig_three_panel(runs: list[RunData], colours: dict[str, str], name: str, title: str) -> Figure:
    """The paper's figure: rudder, tracking error, trajectory in the vertical plane."""
    plt = _plt()
    fig, ax = plt.subplots(3, 1, figsize=FIGSIZE, constrained_layout=True)
    for i, r in enumerate(runs):
        c = colours[r.label]
        t = r.d["time_s"]
        ls = LINESTYLES[i % len(LINESTYLES)]  # overlaid runs stay apart where they coincide
        ax[0].step(t, r.d["control/beta_rad"], where="post", color=c, lw=0.9, ls=ls, alpha=0.85, label=r.label)
        ax[1].plot(t, r.d["plant/state"][:, 4], color=c, lw=1.2, ls=ls, alpha=0.85, label=r.label)
        x, z = r.d["plant/position_m"][:, 0], r.d["plant/position_m"][:, 1]
        floor = r.d["seafloor/height_m"]
        ax[2].plot(x, z, color=c, lw=1.4, label=f"{r.label}: vehicle")
        ax[2].plot(x, floor + r.ref_alt, color=c, lw=0.8, ls="--", alpha=0.8, label=f"{r.label}: reference")
        ax[2].fill_between(x, floor, np.nanmin(floor) - 5.0, color=c, alpha=0.10, lw=0)
        ax[2].plot(x, floor, color=c, lw=0.8, alpha=0.6)
    bmax = max(r.beta_max_rad for r in runs)
    for s in (-1, 1):
        ax[0].axhline(s * bmax, color="k", lw=0.6, ls=":")
    judged = _judged_windows(runs)
    for lo, hi in judged:  # the part of the rudder trace the oscillating verdict judges
        ax[0].axvspan(lo, hi, color="0.5", alpha=0.15, lw=0)
    ax[0].set(ylabel="rudder beta [rad]", xlabel="time [s]", title="controlled input")
    ax[1].axhline(0.0, color="k", lw=0.6)
    ax[1].set(ylabel="tracking error kappa [m]", xlabel="time [s]", title="tracking error (altitude - reference)")
    ax[2].set(
        xlabel="distance along track x [m]",
        ylabel="height z [m]",
        title="vertical plane: vehicle (solid), reference (dashed), sea floor (shaded)",
    )
    _legend_below(fig, ax[0], len(runs))
    cap = (
        "Rudder angle (bounds dotted), tracking error, and the trajectory in the vertical plane with the "
        "sea floor and the reference line, as in the paper's figs. 2-7."
    )
    if judged:
        cap += (
            " Shaded on the rudder panel: the window the oscillating verdict judges (the last 20 s of the run; "
            + "; ".join(_judged_text(r) for r in runs if _judged_window(r))
            + ")."
        )
    return Figure(name, title, cap, _png(fig))


def _judged_window(r: RunData) -> tuple[float, float] | None:
    """The judged window of a run's oscillation verdict (``oscillation_window_start_s`` to the end),
    None for a file written before issue 33."""
    lo, hi = r.summary.get("oscillation_window_start_s"), r.summary.get("end_time_s")
    if lo is None or hi is None or not (np.isfinite(lo) and np.isfinite(hi)):
        return None
    return float(lo), float(hi)


def _judged_windows(runs: list[RunData]) -> list[tuple[float, float]]:
    return sorted({w for w in map(_judged_window, runs) if w is not None})


def _judged_text(r: RunData) -> str:
    lo, hi = _judged_window(r)
    steady, transient = r.summary.get("oscillation_steady_rad"), r.summary.get("oscillation_transient_rad")
    return f"{r.label}: {lo:g}-{hi:g} s, oscillation there {steady:.2f} rad, before it {transient:.2f} rad"


def fig_pitch(runs: list[RunData], colours) -> Figure:
    """Pitch relative to the floor of every run, with the heading-backward limits."""
    plt = _plt()
    fig, ax = plt.subplots(1, 1, figsize=(8.0, 3.0), constrained_layout=True)
    for r in runs:
        ax.plot(r.d["time_s"], r.d["plant/state"][:, 3], color=colours[r.label], lw=1.1, label=r.label)
    for s in (-1, 1):
        ax.axhline(s * math.pi / 2, color="k", lw=0.7, ls=":")
    ax.set(
        xlabel="time [s]",
        ylabel="pitch theta [rad]",
        title="pitch relative to the sea floor (dotted: |theta| = pi/2, heading backward beyond)",
    )
    _legend_below(fig, ax, len(runs))
    return Figure(
        "pitch", "Pitch", "Pitch relative to the floor; beyond the dotted lines the vehicle heads backward.", _png(fig)
    )


def fig_estimation(r: RunData, colour: str, name: str) -> Figure:
    """Estimation error of altitude and pitch with the EKF's 2-sigma band, of one run."""
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(8.0, 4.6), constrained_layout=True, sharex=True)
    t = r.d["time_s"]
    est, tru, cov = r.d["estimate/state"], r.d["plant/state"], r.d["estimate/covariance_diag"]
    for a, i, lab, unit in ((ax[0], 4, "altitude (kappa)", "m"), (ax[1], 3, "pitch (theta)", "rad")):
        e = est[:, i] - tru[:, i]
        s2 = 2.0 * np.sqrt(np.maximum(cov[:, i], 0.0))
        a.fill_between(t, -s2, s2, color=colour, alpha=0.2, lw=0, label="EKF 2-sigma")
        a.plot(t, e, color=colour, lw=0.9, label="estimate - truth")
        a.axhline(0.0, color="k", lw=0.5)
        a.set(ylabel=f"error [{unit}]", title=f"estimation error, {lab}")
        finite = e[np.isfinite(e)]
        if finite.size:
            lim = max(
                np.percentile(np.abs(finite), 99.5) * 1.5, np.nanmedian(s2) * 2 if np.isfinite(s2).any() else 0, 1e-6
            )
            a.set_ylim(-lim, lim)
    ax[1].set_xlabel("time [s]")
    ax[0].legend(loc="upper right", ncol=2)
    return Figure(
        name,
        f"Estimation error: {r.label}",
        "Estimate minus truth with the EKF's 2-sigma band (zero band: the true state was used).",
        _png(fig),
    )


TRANSIENT_S = 30.0  # the zoomed view of the transient: the first 30 s
PLAN_FAN_EVERY = 5  # the transient view draws the predicted tracking error of every 5th step's plan


def fig_transient(runs: list[RunData], colours: dict[str, str], t_max_s: float = TRANSIENT_S) -> Figure:
    """The first ``t_max_s`` of the rudder (a step plot, the input as applied) and of the tracking
    error of every run: the input's oscillation, which the whole-run figure hides, shows here."""
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(8.0, 4.8), constrained_layout=True, sharex=True)
    for r in runs:
        t = r.d["time_s"]
        sel = t <= t_max_s
        c = colours[r.label]
        ax[0].step(t[sel], r.d["control/beta_rad"][sel], where="post", color=c, lw=0.9, label=r.label)
        ax[0].plot(t[sel], r.d["control/beta_rad"][sel], ".", color=c, ms=2.5)
        ax[1].step(t[sel], r.d["plant/state"][sel, 4], where="post", color=c, lw=1.0, label=r.label)
        fan = r.d.get("prediction/state")
        if fan is not None and fan.ndim == 3 and fan.shape[0] == t.size:  # output.predictions: the plan fan
            dt = float(t[1] - t[0]) if t.size > 1 else 1.0
            ahead = dt * np.arange(1, fan.shape[1] + 1)
            for k in np.flatnonzero(sel)[::PLAN_FAN_EVERY]:
                ax[1].plot(t[k] + ahead, fan[k, :, 4], color=c, lw=0.5, alpha=0.45)
    bmax = max(r.beta_max_rad for r in runs)
    for s in (-1, 1):
        ax[0].axhline(s * bmax, color="k", lw=0.6, ls=":")
    ax[1].axhline(0.0, color="k", lw=0.6)
    ax[0].set(ylabel="rudder beta [rad]", title=f"transient, first {t_max_s:g} s: rudder per control step")
    ax[1].set(ylabel="tracking error kappa [m]", xlabel="time [s]", title="tracking error")
    _legend_below(fig, ax[0], len(runs))
    return Figure(
        "transient",
        f"Transient (first {t_max_s:g} s)",
        "Rudder (one step per control period, dots at the step times; bounds dotted) and tracking error "
        f"over the first {t_max_s:g} s: the input's oscillation in the transient. Runs that recorded "
        f"their plans (output.predictions) show the tracking error each {PLAN_FAN_EVERY}th step's plan "
        "predicted over its horizon (thin lines: the plan fan).",
        _png(fig),
    )
