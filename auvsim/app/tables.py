"""Rich tables of summary figures (shared by run, sweep and report)."""

from __future__ import annotations

from rich.table import Table

from ..core.textsafe import markup_safe
from ..results.metrics import CONVERGED, FIELDS, format_value, is_converged
from ..results.metrics import label as field_label


def summary_table(summary: dict, title: str = "", n_states: int | None = None) -> Table:
    """The summary of one run as a Rich table: every figure of :data:`auvsim.results.metrics.FIELDS` with its unit
    (``n_states``, the run's state count, gives the NEES's band; default ``summary["_n_states"]``)."""
    n_states = n_states or summary.get("_n_states")
    t = Table(
        title=title,
        show_header=True,
        header_style="bold",
        caption=markup_safe(f"verdict rule: {summary.get('verdict_rule', '')}") if "verdict_rule" in summary else None,
    )
    t.add_column("figure")
    t.add_column("value", justify="right")
    for key, (_label, _unit, _fmt) in FIELDS.items():
        if key not in summary:
            continue
        if key == "verdict_rule":
            continue
        if key.startswith("backward_") and summary.get("headed_backward") != "yes":
            continue
        if key == "end_time_s" and summary.get("verdict") in (*CONVERGED, "not converged"):
            continue
        style = ""
        if key == "verdict":
            style = (
                "bold green"
                if summary[key] == "converged"
                else ("bold yellow" if is_converged(summary[key]) else "bold red")
            )
        if key == "reliability" and summary[key] != "reliable":
            style = "bold red"
        t.add_row(field_label(key, n_states), markup_safe(format_value(key, summary[key])), style=style)
    return t


def _fmt(v, fmt=".1f", unit=""):
    import math

    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{format(v, fmt)}{unit}"


ROA_CAPTION = (
    "region: the converged offsets (m), every interval of them; fails: the nearest failing grid "
    "offsets below / above the interval around the smallest |offset|; refined: that interval after "
    "--refine; safe: the offsets converged without heading backward or violating a state bound; "
    "smooth: converged without oscillating; paper: the paper's offsets 20/50/100 m, S smooth, C converged "
    "(oscillating), F fails, - not run; conv.: cases converged / cases; settle, TV: median settling "
    "time and median total variation of beta, of converged cases"
)
MEMBERSHIP_CODE = {"smooth": "S", "converged": "C", "fails": "F", "-": "-"}
REGION_COLUMNS = ("region", "fails", "refined", "safe", "smooth")  # cells of offsets and intervals (m)


def intervals_text(ivs) -> str:
    """A region as text: its intervals joined by ' + ' ("[-40, 20] + [40, 100]"), or "none"."""
    return " + ".join(f"[{lo:g}, {hi:g}]" for lo, hi in ivs) if ivs else "none"


def config_keys(spec) -> list[str]:
    """The configuration columns of a sweep's tables: the axes other than the offset with more than
    one value (an axis of one value names no row and only widens the table); a sweep of one
    configuration keeps its axes."""
    from .sweep import OFFSET_KEY

    every = [k for k in spec.axes if k != OFFSET_KEY]
    return [k for k in every if len(spec.axes[k]) > 1] or every


def roa_cells(state, rows: list[dict] | None = None) -> tuple[list[str], list[list[str]], list[str], list[list[str]]]:
    """The region-of-attraction table as text cells (shared by the terminal and the report),
    and the convergence-probability table (empty when there is one seed). ``rows``: the
    :func:`auvsim.app.sweep.roa_table_rows` of ``state`` when already computed."""
    from .sweep import OFFSET_KEY, roa_table_rows

    rows = roa_table_rows(state) if rows is None else rows
    spec = state.spec
    keys = config_keys(spec)
    has_off = OFFSET_KEY in spec.axes
    header = [k.rsplit(".", 1)[-1] for k in keys] or ["case"]
    if has_off:
        header += ["region", "fails", "refined", "safe", "smooth", "paper"]
    header += ["conv.", "settle s", "TV rad"]
    out = []
    for r in rows:
        cells = [str(r["config"][k]) for k in keys] or ["base"]
        if has_off:
            g, ref, regions = r["roa_grid"], r["roa_refined"], r["regions"]
            cells.append(intervals_text(r["grid_regions"]))
            if g is None:
                cells += ["-", "-"]
            else:
                lo, hi, below, above = g
                cells.append(
                    f"{'-' if below is None else format(below, 'g')} / {'-' if above is None else format(above, 'g')}"
                )
                cells.append("-" if ref is None or ref[:2] == g[:2] else f"[{ref[0]:g}, {ref[1]:g}]")
            cells.append(intervals_text(regions["safe"]))
            cells.append(intervals_text(regions["smooth"]))
            cells.append("/".join(MEMBERSHIP_CODE[m] for m in r["paper_offsets"].values()))
        share = f"{round(r['converged_share'] * r['cases'])}/{r['cases']}"
        if r["errors"]:
            share += f", {r['errors']} err"
        cells += [share, _fmt(r["median_settling_time_s"], ".1f"), _fmt(r["median_tv_beta_rad"], ".1f")]
        out.append(cells)
    p_header, p_rows = [], []
    if spec.seeds > 1 and has_off:
        offs = sorted({o for r in rows for o in r["probability"]})
        p_header = [k.rsplit(".", 1)[-1] for k in keys] or ["case"]
        p_header += [f"{o:g}" for o in offs]
        for r in rows:
            p_rows.append(
                ([str(r["config"][k]) for k in keys] or ["base"]) + [_fmt(r["probability"].get(o), ".2f") for o in offs]
            )
    return header, out, p_header, p_rows


REFINEMENT_CAPTION = (
    "boundaries of: the regions whose boundaries were refined; cases: the sweep's cases (grid and "
    "refined, every seed); full grid: the cases of a grid at the resolution over the sweep's span "
    "(the other axes and seeds as they are)"
)
MAP_CAPTION = (
    "area of each region over the plane (offset x the second axis), with its bounds in parentheses: the "
    "cells wholly in it, and those plus the cells its boundary crosses; cell: the largest cell a refined "
    "boundary crosses (the resolution reached; the other regions' boundaries are as fine only where they "
    "run along a refined one); cases: run for this configuration; full grid: at the resolution"
)
MAP_CAPTION_SHORT = "area (bounds): estimate (cells wholly in the region - those plus the cells its boundary crosses)"


def refinement_cells(state, res) -> tuple[str, list[str], list[list[str]]]:
    """What the refinement of a sweep took: its resolution, the cases it ran and a full grid's at that
    resolution, as (caption, header, rows)."""
    from .sweep import grid_equivalent

    n, grid = len(state.rows), grid_equivalent(state.spec, res)
    share = f"{100 * n / grid:.1f} %" if grid else "-"
    return (
        REFINEMENT_CAPTION,
        ["resolution", "boundaries of", "cases", "full grid", "share"],
        [[res.text(), ", ".join(res.follow), str(n), str(grid), share]],
    )


def _area(t) -> str:
    est, lo, hi = t
    return f"{est:.3g} ({lo:.3g}-{hi:.3g})"


def refinement_line(state, res) -> str:
    """What the refinement took, in one line: "refined to 0.1 m: 39 cases; a grid at that
    resolution: 2401 (1.6 %)"."""
    _caption, _header, ((text, follows, n, grid, share),) = refinement_cells(state, res)
    which = "" if res.follow == ("attraction",) else f" (the boundaries of {follows})"
    return f"refined to {text}{which}: {n} cases; a grid at that resolution: {grid} ({share})"


def map_cells(state, res, maps=None) -> tuple[str, list[str], list[list[str]]]:
    """The two-dimensional regions of a sweep per configuration: the areas of the regions of
    attraction, safe and smooth (with bounds), the cell the boundary reached, the cases and a full
    grid's, as (caption, header, rows). ``maps``: :func:`auvsim.app.sweep.region_maps` when computed."""
    from .sweep import region_maps
    from .sweep.roa2d import plane_config_keys, unit_of

    spec = state.spec
    maps = region_maps(spec, state.rows, res) if maps is None else maps
    every = plane_config_keys(spec, res.key)
    keys = [k for k in every if len(spec.axes[k]) > 1] or every
    area_unit = f"m {unit_of(res.key)}"  # the offset's unit times the second axis' unit
    header = ([k.rsplit(".", 1)[-1] for k in keys] or ["case"]) + [
        f"attraction [{area_unit}]",
        f"safe [{area_unit}]",
        f"smooth [{area_unit}]",
        "cell",
        "cases",
        "full grid",
    ]
    rows = []
    for m in maps:
        cell = f"{m.cell_size[0]:.4g} m x {m.cell_size[1]:.4g} {unit_of(res.key)}" if m.cell_size[0] else "-"
        rows.append(
            ([str(m.config[k]) for k in keys] or ["base"])
            + [_area(m.areas[r]) for r in ("attraction", "safe", "smooth")]
            + [cell, str(m.cases), str(m.grid_cases)]
        )
    return MAP_CAPTION, header, rows


def _plain_table(title: str, caption: str, header: list[str], rows: list[list[str]]) -> Table:
    t = Table(title=title, caption=caption, header_style="bold", box=None, padding=(0, 1), collapse_padding=True)
    for i, h in enumerate(header):
        t.add_column(markup_safe(h, False), justify="left" if i == 0 else "right")
    for r in rows:
        t.add_row(*(markup_safe(c, False) for c in r))
    return t


def roa_tables(state, title_suffix: str = "", resolution=None) -> list[Table]:
    """The region-of-attraction table of a sweep, and convergence probabilities where seeds > 1.
    Laid out for an 80-column terminal: one line per configuration value, intervals never
    wrapped, and 'fails' replaced by 'refined' when the sweep was refined (the report has both);
    only the axes with more than one value name the configurations. With ``resolution`` (a
    refined sweep's :class:`auvsim.app.sweep.Resolution`): what the refinement took; for a region
    over two axes, the regions' areas per configuration instead of the intervals (the report has
    both)."""
    header, rows, p_header, p_rows = roa_cells(state)
    n_cfg = max(1, len(config_keys(state.spec)))
    refined = any(r.case.refined for r in state.rows.values())
    drop = {"fails"} if refined else {"refined"}
    keep = [i for i, h in enumerate(header) if i < n_cfg or h not in drop]
    t = Table(
        title=f"region of attraction (initial offset, m){title_suffix}",
        header_style="bold",
        caption=ROA_CAPTION,
        box=None,
        padding=(0, 1),
        collapse_padding=True,
        show_edge=False,
    )
    t.add_column("\n".join(markup_safe(h, False) for h in header[:n_cfg]))
    for i in keep[n_cfg:]:
        h = header[i]
        t.add_column(
            markup_safe(h, False),
            justify="center" if h in ("region", "fails", "refined", "safe", "smooth") else "right",
            no_wrap=True,
        )
    sets = {i for i, h in enumerate(header) if h in REGION_COLUMNS}
    for r in rows:  # a region's intervals one per line, never wrapped inside (each made safe, then joined:
        # a newline made safe would print as a literal \x0a)
        cells = [
            "\n".join(markup_safe(p, False) for p in r[i].split(" + ")) if i in sets else markup_safe(r[i], False)
            for i in keep[n_cfg:]
        ]
        t.add_row("\n".join(markup_safe(c, False) for c in r[:n_cfg]), *cells)
        t.add_section()
    tables = [t]
    if p_rows:
        p = Table(
            title="convergence probability per initial offset (m)",
            header_style="bold",
            box=None,
            padding=(0, 1),
            collapse_padding=True,
        )
        p.add_column("\n".join(markup_safe(h, False) for h in p_header[:n_cfg]))
        for h in p_header[n_cfg:]:
            p.add_column(markup_safe(h, False), justify="right")
        for r in p_rows:
            p.add_row("\n".join(markup_safe(c, False) for c in r[:n_cfg]), *(markup_safe(c, False) for c in r[n_cfg:]))
        tables.append(p)
    if resolution is not None and resolution.plane:
        # a region over two axes: its areas; the intervals per grid value of the second axis (a row
        # each, too wide for 80 columns) and the probabilities per offset are the report's
        _caption, header, rows = map_cells(state, resolution)
        keep = [i for i, h in enumerate(header) if h != "cell"]  # the report has it; 80 columns do not
        tables = [
            _plain_table(
                f"regions over the offset and {resolution.key}{title_suffix}",
                MAP_CAPTION_SHORT,
                [header[i] for i in keep],
                [[r[i] for i in keep] for r in rows],
            )
        ]
    tables.extend(consistency_table(state))
    if resolution is not None:
        line = Table.grid()
        line.add_row(markup_safe(refinement_line(state, resolution), False))
        tables.append(line)
    return tables


def consistency_table(state) -> list[Table]:
    """The estimator's Monte Carlo NEES per configuration against the band for the average
    (none without seeds or without an estimator)."""
    from .sweep.roa import consistency_rows

    rows = [r for r in consistency_rows(state) if r["transient"] == r["transient"]]
    if not rows:
        return []
    bands = {tuple(round(float(b), 2) for b in r["band"]) for r in rows}  # one per state count of the vehicles
    lo, hi = rows[0]["band"]
    title = f" [{lo:.2f}, {hi:.2f}]" if len(bands) == 1 else ": each configuration's, by its vehicle's state count"
    t = Table(
        title=f"estimator consistency: mean NEES over the seeds (95 % band of the average{title})",
        header_style="bold",
        box=None,
        padding=(0, 1),
        collapse_padding=True,
    )
    for h in ("configuration", "runs", "transient", "cruise") + (("band",) if len(bands) > 1 else ()):
        t.add_column(h, justify="left" if h == "configuration" else "right")
    for r in rows:
        band = (f"{r['band'][0]:.2f}-{r['band'][1]:.2f}",) if len(bands) > 1 else ()
        t.add_row(
            ", ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in r["config"].items()) or "base",
            str(r["runs"]),
            _fmt(r["transient"], ".3g"),
            _fmt(r["cruise"], ".3g"),
            *band,
        )
    return [t]
