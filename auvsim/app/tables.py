"""Rich tables of summary figures (shared by run, sweep and report)."""

from __future__ import annotations

from rich.table import Table

from ..results.metrics import CONVERGED, FIELDS, format_value, is_converged
from ..core.textsafe import markup_safe


def summary_table(summary: dict, title: str = "") -> Table:
    """The summary of one run as a Rich table: every figure of :data:`auvsim.results.metrics.FIELDS` with its unit."""
    t = Table(title=title, show_header=True, header_style="bold",
              caption=markup_safe(f"verdict rule: {summary.get('verdict_rule', '')}") if "verdict_rule" in summary else None)
    t.add_column("figure")
    t.add_column("value", justify="right")
    for key, (label, _unit, _fmt) in FIELDS.items():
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
            style = "bold green" if summary[key] == "converged" else ("bold yellow" if is_converged(summary[key]) else "bold red")
        if key == "reliability" and summary[key] != "reliable":
            style = "bold red"
        t.add_row(label, markup_safe(format_value(key, summary[key])), style=style)
    return t


def _fmt(v, fmt=".1f", unit=""):
    import math

    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{format(v, fmt)}{unit}"


ROA_CAPTION = ("region: the converged offsets (m), every interval of them; fails: the nearest failing grid "
               "offsets below / above the interval around the smallest |offset|; refined: that interval after "
               "--refine; safe: the offsets converged without heading backward or violating a state bound; "
               "smooth: converged without oscillating; paper: the paper's offsets 20/50/100 m, S smooth, C converged "
               "(oscillating), F fails, - not run; conv.: cases converged / cases; settle, TV: median settling "
               "time and median total variation of beta, of converged cases")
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
                cells.append(f"{'-' if below is None else format(below, 'g')} / {'-' if above is None else format(above, 'g')}")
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
            p_rows.append(([str(r["config"][k]) for k in keys] or ["base"])
                          + [_fmt(r["probability"].get(o), ".2f") for o in offs])
    return header, out, p_header, p_rows


def roa_tables(state, title_suffix: str = "") -> list[Table]:
    """The region-of-attraction table of a sweep, and convergence probabilities where seeds > 1.
    Laid out for an 80-column terminal: one line per configuration value, intervals never
    wrapped, and 'fails' replaced by 'refined' when the sweep was refined (the report has both);
    only the axes with more than one value name the configurations."""
    header, rows, p_header, p_rows = roa_cells(state)
    n_cfg = max(1, len(config_keys(state.spec)))
    refined = any(r.case.refined for r in state.rows.values())
    drop = {"fails"} if refined else {"refined"}
    keep = [i for i, h in enumerate(header) if i < n_cfg or h not in drop]
    t = Table(title=f"region of attraction (initial offset, m){title_suffix}", header_style="bold",
              caption=ROA_CAPTION, box=None, padding=(0, 1), collapse_padding=True, show_edge=False)
    t.add_column("\n".join(markup_safe(h, False) for h in header[:n_cfg]))
    for i in keep[n_cfg:]:
        h = header[i]
        t.add_column(markup_safe(h, False), justify="center" if h in ("region", "fails", "refined", "safe", "smooth")
                     else "right", no_wrap=True)
    sets = {i for i, h in enumerate(header) if h in REGION_COLUMNS}
    for r in rows:  # a region's intervals one per line, never wrapped inside
        cells = [r[i].replace(" + ", "\n") if i in sets else r[i] for i in keep[n_cfg:]]
        t.add_row("\n".join(markup_safe(c, False) for c in r[:n_cfg]), *[markup_safe(c, False) for c in cells])
        t.add_section()
    tables = [t]
    if p_rows:
        p = Table(title="convergence probability per initial offset (m)", header_style="bold", box=None,
                  padding=(0, 1), collapse_padding=True)
        p.add_column("\n".join(markup_safe(h, False) for h in p_header[:n_cfg]))
        for h in p_header[n_cfg:]:
            p.add_column(markup_safe(h, False), justify="right")
        for r in p_rows:
            p.add_row("\n".join(markup_safe(c, False) for c in r[:n_cfg]), *(markup_safe(c, False) for c in r[n_cfg:]))
        tables.append(p)
    tables.extend(consistency_table(state))
    return tables


def consistency_table(state) -> list[Table]:
    """The estimator's Monte Carlo NEES per configuration against the band for the average
    (none without seeds or without an estimator)."""
    from .sweep.roa import consistency_rows

    rows = [r for r in consistency_rows(state) if r["transient"] == r["transient"]]
    if not rows:
        return []
    lo, hi = rows[0]["band"]
    t = Table(title=f"estimator consistency: mean NEES over the seeds (95 % band of the average "
                    f"[{lo:.2f}, {hi:.2f}])", header_style="bold", box=None, padding=(0, 1), collapse_padding=True)
    for h in ("configuration", "runs", "transient", "cruise"):
        t.add_column(h, justify="left" if h == "configuration" else "right")
    for r in rows:
        t.add_row(", ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in r["config"].items()) or "base", str(r["runs"]),
                  _fmt(r["transient"], ".3g"), _fmt(r["cruise"], ".3g"))
    return [t]
