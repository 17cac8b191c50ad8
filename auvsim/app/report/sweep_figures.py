"""The figures of sweeps: owns the region of attraction, settling time and input oscillation,
convergence probability and solve-time figures of a sweep (:func:`sweep_figures`) and the 2-D
region map over the offset and an initial-state key (:func:`fig_region_map`). The drawing itself
(matplotlib, PNG bytes, colours, markers) is :mod:`.figures`', through which every figure is
rendered (its ``_png``), as the run figures are.
"""

from __future__ import annotations

import math

import numpy as np

from ...results.metrics import is_converged
from . import figures
from .figures import LINESTYLES, MARKERS, PALETTE, VERDICT_COLOURS, Figure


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
    plt = figures._plt()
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
                figures._png(fig, legend),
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
                figures._png(fig, legend),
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
                    figures._png(fig, legend),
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
            figures._png(fig, legend),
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

    plt = figures._plt()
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
        figures._png(fig),
    )
