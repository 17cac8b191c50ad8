"""The report's figure of a size sweep: input oscillation and settling time against the
vehicle's ``length_scale``, one line per weight mode (and per other configuration),
median over the offsets of each size (issue 11's test of the paper's claims)."""

from __future__ import annotations

import math

import numpy as np

from .figures import PALETTE, Figure, _plt, _png

SIZE_KEY = "vehicle.length_scale"


def size_figure(state, stem: str) -> Figure | None:
    """None unless the sweep has a ``vehicle.length_scale`` axis with two or more values."""
    from ...results.metrics import is_converged
    from ..sweep import OFFSET_KEY

    spec = state.spec
    if len(spec.axes.get(SIZE_KEY, [])) < 2:
        return None
    keys = list(spec.axes)
    i_size = keys.index(SIZE_KEY)
    groups: dict[tuple, dict[float, list]] = {}
    for r in state.rows.values():
        other = tuple((k, v) for k, v in zip(keys, r.case.values) if k not in (SIZE_KEY, OFFSET_KEY))
        groups.setdefault(other, {}).setdefault(float(r.case.values[i_size]), []).append(r)
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(8.0, 6.0), constrained_layout=True, sharex=True)
    from .bounds import MAX_LEGEND, shown

    drawn, more = shown(sorted(groups.items(), key=lambda g: str(g[0])))
    for j, (other, by_size) in enumerate(drawn):
        sizes = sorted(by_size)
        osc = [_median([(r.summary or {}).get("oscillation_rad") for r in by_size[L]]) for L in sizes]
        settle = [
            _median([(r.summary or {}).get("settling_time_s") for r in by_size[L] if is_converged(r.verdict)])
            for L in sizes
        ]
        label = ", ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in other) or "base"
        c = PALETTE[j % len(PALETTE)]
        ax[0].plot(sizes, osc, "o-", color=c, label=label)
        ax[1].plot(sizes, settle, "o-", color=c, label=label)
    ax[0].set_yscale("symlog", linthresh=1.0)
    ax[0].axhline(1.0, color="k", lw=0.7, ls=":")
    ax[0].set(ylabel="input oscillation [rad]", title="input oscillation against vehicle size (dotted: threshold)")
    ax[1].set(
        ylabel="settling time [s]",
        xlabel="vehicle length scale L (x the file's size)",
        title="settling time of converged cases against vehicle size",
    )
    if len(drawn) <= MAX_LEGEND:
        ax[0].legend(loc="upper right", fontsize=8)
    return Figure(
        f"{stem}_size",
        "Oscillation and settling time against vehicle size",
        "Median over the swept offsets of each size; settling time over converged cases only. "
        "The verdict calls a converged run oscillating above the dotted line." + more,
        _png(fig),
    )


def _median(vals) -> float:
    v = [x for x in vals if isinstance(x, (int, float)) and math.isfinite(x)]
    return float(np.median(v)) if v else math.nan
