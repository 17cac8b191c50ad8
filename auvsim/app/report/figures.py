"""The report's figures, drawn with matplotlib (Agg backend, imported only here) into PNG bytes:
the paper's three-panel figure, pitch and estimation error of runs; region of attraction,
settling time, convergence probability and solve times of sweeps."""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import numpy as np

from ...results.metrics import is_converged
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


# -- sweep figures --------------------------------------------------------------------------------


def _cfg_label(cfg: dict) -> str:
    return ", ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in cfg.items()) or "base"


def sweep_figures(state, f, stem: str, facts: dict, roa_rows: list[dict] | None = None) -> list[Figure]:
    """The figures of a sweep (its state and open file ``f``): region of attraction, settling time
    and input oscillation, convergence probability (with seeds), solve-time distribution. At most
    :data:`~.bounds.MAX_FIGURE_CONFIGS` configurations are drawn; per-case groups of ``f`` are
    opened only when ``facts["read_groups"]`` (else the per-case medians of the table are drawn).
    ``roa_rows``: :func:`auvsim.app.sweep.roa_table_rows` of ``state`` when already computed."""
    from ...results.probe import DEEP_CASES
    from ..sweep import OFFSET_KEY, configurations, offset_of, roa_table_rows, rows_by_config
    from .bounds import MAX_LEGEND, shown

    spec = state.spec
    plt = _plt()
    figs = []
    keys = [k for k in spec.axes if k != OFFSET_KEY]
    grouped = rows_by_config(state)  # one pass over the cases
    configs, more = shown(configurations(spec))
    varied = [i for i, k in enumerate(keys) if len(spec.axes[k]) > 1]  # an axis of one value labels nothing
    labels = [_cfg_label({keys[i]: c[i] for i in varied}) if varied else "base" for c in configs]
    colours = {c: PALETTE[i % len(PALETTE)] for i, c in enumerate(configs)}
    rows_by_cfg = {c: list(grouped.get(c, {}).values()) for c in configs}
    has_off = OFFSET_KEY in spec.axes
    legend = len(configs) <= MAX_LEGEND
    no_legend = "" if legend else f" Colours per configuration (no legend for {len(configs)} configurations)."
    if has_off:
        entries = {
            tuple(e["config"].values()): e for e in (roa_rows if roa_rows is not None else roa_table_rows(state))
        }
        fig, ax = plt.subplots(figsize=(8.0, 1.0 + 0.55 * len(configs)), constrained_layout=True)
        # one scatter call per (verdict, refined) group, not per case: 20,000 cases draw in seconds
        groups: dict[tuple[str, bool], tuple[list, list]] = {}
        for yi, c in enumerate(configs):
            for r in rows_by_cfg[c]:
                jitter = 0.12 * (r.case.rep - (spec.seeds - 1) / 2) / max(1, spec.seeds)
                xs, ys = groups.setdefault((r.verdict, bool(r.case.refined)), ([], []))
                xs.append(offset_of(spec, r.case))
                ys.append(yi + jitter)
        seen = set()
        for (v, refined), (xs, ys) in groups.items():
            ax.scatter(
                xs,
                ys,
                c=VERDICT_COLOURS.get(v, "#000"),
                marker="D" if refined else "o",
                s=22 if refined else 34,
                edgecolors="none",
                label=None if v in seen else v,
                zorder=3,
            )
            seen.add(v)
        past = False
        for yi, c in enumerate(configs):
            ref = entries.get(c, {}).get("roa_refined")
            if ref is not None:
                for edge in ref[:2]:
                    ax.plot([edge, edge], [yi - 0.35, yi + 0.35], color="k", lw=1.5, zorder=4)
                # an edge at the grid's end with no failure beyond it: the region may go on past the grid
                for edge, beyond, marker in ((ref[0], ref[2], "<"), (ref[1], ref[3], ">")):
                    if beyond is None:
                        ax.scatter([edge], [yi], marker=marker, s=70, c="k", zorder=5)
                        past = True
        ax.set_yticks(range(len(configs)), labels)
        ax.set_ylim(-0.6, len(configs) - 0.4)
        ax.set(xlabel="initial offset [m] (positive = above the reference)", title="region of attraction")
        if any(refined for _v, refined in groups):
            ax.scatter([], [], marker="D", c="grey", s=22, label="refined case")
        ax.plot([], [], color="k", lw=1.5, label="region boundary")
        if past:
            ax.scatter([], [], marker=">", c="k", s=50, label="region goes on past the grid")
        fig.legend(loc="outside lower center", ncol=5, fontsize=8)
        figs.append(
            Figure(
                f"{stem}_roa",
                "Region of attraction",
                "Each case coloured by verdict (diamonds: cases added by --refine); black bars: the edges "
                "of the converged interval around the smallest |offset|; black arrows: an edge at the "
                "grid's end with no failure beyond it (the region may go on past the grid). Rows are "
                "labelled by the axes with more than one value." + more,
                _png(fig, legend),
            )
        )

        fig, ax = plt.subplots(2, 1, figsize=(8.0, 6.0), constrained_layout=True, sharex=True)
        drawn = False
        for c, lab in zip(configs, labels):
            pts = sorted(
                ((offset_of(spec, r.case), r.summary or {}, r.verdict) for r in rows_by_cfg[c]), key=lambda t: t[0]
            )
            conv = [(o, s) for o, s, v in pts if is_converged(v)]
            if conv:
                drawn = True
                style = dict(
                    color=colours[c],
                    label=lab,
                    ms=4,
                    lw=1.2,
                    alpha=0.85,
                    marker=MARKERS[len(ax[0].lines) % len(MARKERS)],
                    ls=LINESTYLES[(len(ax[0].lines) // len(MARKERS)) % len(LINESTYLES)],
                )
                ax[0].plot([o for o, _ in conv], [s["settling_time_s"] for _, s in conv], **style)
                ax[1].plot([o for o, _ in conv], [s["tv_beta_rad"] for _, s in conv], **style)
        ax[0].set(ylabel="settling time [s]", title="settling time of converged cases")
        ax[1].set(
            ylabel="total variation of beta [rad]",
            xlabel="initial offset [m]",
            title="input oscillation (total variation of beta) of converged cases",
        )
        if not drawn:
            ax[0].text(0.5, 0.5, "no converged case", transform=ax[0].transAxes, ha="center")
        elif legend:  # beside the data, never on it
            fig.legend(
                *ax[0].get_legend_handles_labels(), loc="outside lower center", ncol=min(4, len(configs)), fontsize=8
            )
        figs.append(
            Figure(
                f"{stem}_settling_tv",
                "Settling time and input oscillation",
                "Per configuration, over the initial offset; converged cases only." + more + no_legend,
                _png(fig, legend),
            )
        )

        if spec.seeds > 1:
            fig, ax = plt.subplots(figsize=(8.0, 3.2), constrained_layout=True)
            for c, lab in zip(configs, labels):
                p = entries.get(c, {}).get("probability")
                if p:
                    ax.plot(list(p), list(p.values()), "o-", ms=3, color=colours[c], label=lab)
            ax.set(
                xlabel="initial offset [m]",
                ylabel="P(converged)",
                ylim=(-0.05, 1.05),
                title=f"convergence probability ({spec.seeds} seeds per offset)",
            )
            if legend:
                ax.legend(loc="lower left", ncol=2)
            figs.append(
                Figure(
                    f"{stem}_probability",
                    "Convergence probability",
                    "Share of the Monte Carlo repetitions that converged, per offset." + more + no_legend,
                    _png(fig, legend),
                )
            )

    # solve-time distribution: per-step times where stored, else per-case medians (from the table
    # when the case groups are not read: a summary-only or a large sweep)
    fig, ax = plt.subplots(figsize=(8.0, max(3.2, 1.2 + 0.3 * len(configs))), constrained_layout=True)
    per_step = False
    data = []
    read_groups = facts.get("read_groups", True)
    for c in configs:
        vals = []
        if not read_groups:
            med = (
                np.array([(r.summary or {}).get("solve_time_median_ms", math.nan) for r in rows_by_cfg[c]], dtype=float)
                * 1e3
            )
            vals.append(med[np.isfinite(med)])
        for r in rows_by_cfg[c] if read_groups else ():
            g = f["cases_data"].get(r.case.key)
            if g is None:
                continue
            if "solver/solve_time_s" in g:
                per_step = True
                st = g["solver/solve_time_s"][()]
                vals.append(st[np.isfinite(st) & (st > 0)] * 1e6)
            elif "summary" in g and "solve_time_median_ms" in g["summary"].attrs:
                vals.append(np.array([float(g["summary"].attrs["solve_time_median_ms"]) * 1e3]))
        data.append(np.concatenate(vals) if vals else np.array([]))
    if any(d.size for d in data):
        ax.boxplot(
            [d if d.size else [np.nan] for d in data], orientation="horizontal", showfliers=False, tick_labels=labels
        )
        allv = np.concatenate([d for d in data if d.size])
        lo, hi = np.percentile(allv, [1, 99])
        if lo > 0 and hi / lo > 20:  # several orders of magnitude (e.g. NMPC next to QPs): log axis
            ax.set_xscale("log")
    ax.set(
        xlabel="solver time per step [us]" if per_step else "median solver time per case [us]",
        title="solve-time distribution"
        + (
            ""
            if per_step
            else " (summary-only file: per-case medians)"
            if read_groups or facts.get("summary_only", True)
            else f" (per-case medians: more than {DEEP_CASES} cases)"
        ),
    )
    figs.append(
        Figure(
            f"{stem}_solve_time",
            "Solve-time distribution",
            "Box: quartiles, whiskers: 1.5 IQR, outliers not drawn; wall time of the solver call alone "
            "(PIQP's solve(), or IPOPT for NMPC)." + more,
            _png(fig, legend),
        )
    )
    return figs


# -- two-dimensional regions ------------------------------------------------------------------------
MAP_CLASS_COLOURS = {
    "safe and smooth": "#2ca02c",
    "safe": "#17becf",
    "smooth": "#1f77b4",
    "converged": "#bcbd22",
    "failed": "#d62728",
    "boundary": "#c7c7c7",
    "unknown": "#ffffff",
}
MAP_BOUNDARY_STYLES = {"attraction": ("-", 1.6), "safe": ("--", 1.1), "smooth": (":", 1.3)}
MAX_MAP_PANELS = 6  # configurations drawn as panels of one region-map figure


def _axis_label(key: str) -> str:
    from ..sweep.roa2d import unit_of

    name = key.split(".", 1)[-1].rsplit("_", 1)[0].replace("_", " ")
    return f"initial {name} [{unit_of(key)}]"


def fig_region_map(maps, res, stem: str) -> Figure:
    """The regions over two axes (:func:`auvsim.app.sweep.region_maps`), one panel per
    configuration: the refined cells filled by the class of their cases (grey: cells a boundary
    crosses), every case as a dot, and the boundaries of the regions of attraction (solid), safe
    (dashed) and smooth (dotted) as the segments that cross their cells."""
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from ..sweep.roa2d import unit_of

    plt = _plt()
    shown_maps = maps[:MAX_MAP_PANELS]
    n = max(1, len(shown_maps))
    cols = 1 if n == 1 else 2
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(8.0, 1.2 + 3.4 * rows), constrained_layout=True, squeeze=False)
    area_unit = f"m {unit_of(res.key)}"
    varied = [k for k in (maps[0].config if maps else {}) if len({str(m.config[k]) for m in maps}) > 1]
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax, m in zip(axes.flat, shown_maps):
        polys = [[(x0, y0), (x1, y0), (x1, y1), (x0, y1)] for x0, x1, y0, y1 in m.cells]
        ax.add_collection(
            PolyCollection(
                polys,
                facecolors=[MAP_CLASS_COLOURS[c] for c in m.cell_classes()],
                edgecolors="none",
                alpha=0.35,
                zorder=1,
            )
        )
        by_class: dict[str, list] = {}
        for p in m.points:
            by_class.setdefault(m.point_class(p), []).append(p)
        for c, pts in by_class.items():
            ax.scatter(
                [p[0] for p in pts], [p[1] for p in pts], s=5, c=MAP_CLASS_COLOURS[c], edgecolors="none", zorder=2
            )
        for region, (ls, lw) in MAP_BOUNDARY_STYLES.items():
            if m.boundary[region]:
                ax.add_collection(
                    LineCollection(m.boundary[region], colors="k", linestyles=ls, linewidths=lw, zorder=3)
                )
        xs = [v for r in m.cells for v in r[:2]] or [0.0]
        ys = [v for r in m.cells for v in r[2:]] or [0.0]
        ax.set_xlim(min(xs), max(xs))
        ax.set_ylim(min(ys), max(ys))
        ax.grid(False)
        est = m.areas["attraction"][0]
        label = _cfg_label({k: m.config[k] for k in varied}) if varied else ""
        ax.set(
            xlabel="initial offset [m]",
            ylabel=_axis_label(res.key),
            title=(f"{label}: " if label else "") + f"area of attraction {est:.3g} {area_unit}",
        )
    handles = [
        Patch(facecolor=MAP_CLASS_COLOURS[c], label=c, alpha=0.7)
        for c in ("safe and smooth", "safe", "smooth", "converged", "failed", "boundary")
    ]
    handles[-1].set_label("cell a boundary crosses")
    handles += [
        Line2D([], [], color="k", ls=ls, lw=lw, label=f"{region} boundary")
        for region, (ls, lw) in MAP_BOUNDARY_STYLES.items()
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=5, fontsize=8)
    more = (
        f" Only the first {MAX_MAP_PANELS} of {len(maps)} configurations are drawn (the table lists them all)."
        if len(maps) > MAX_MAP_PANELS
        else ""
    )
    return Figure(
        f"{stem}_region_map",
        "Regions over two axes",
        f"The regions over the initial offset and {res.key}, the boundaries of {', '.join(res.follow)} "
        f"refined to {res.text()}: every case a dot, "
        "coloured by the class of its cases (every repetition converged without heading backward or "
        "violating a state bound: safe; without oscillating: smooth; converged otherwise; failed), the "
        "refined cells filled by the class their cases share (grey: a boundary crosses the cell); black: "
        "the boundaries of the regions of attraction (solid), safe (dashed) and smooth (dotted)." + more,
        _png(fig),
    )
