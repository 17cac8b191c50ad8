"""Rich tables of summary figures (shared by run, sweep and report)."""

from __future__ import annotations

from rich.table import Table

from .metrics import FIELDS, format_value


def summary_table(summary: dict, title: str = "") -> Table:
    t = Table(title=title, show_header=True, header_style="bold",
              caption=f"verdict rule: {summary.get('verdict_rule', '')}" if "verdict_rule" in summary else None)
    t.add_column("figure")
    t.add_column("value", justify="right")
    for key, (label, _unit, _fmt) in FIELDS.items():
        if key not in summary:
            continue
        if key == "verdict_rule":
            continue
        if key.startswith("backward_") and summary.get("headed_backward") != "yes":
            continue
        if key == "end_time_s" and summary.get("verdict") in ("converged", "not converged"):
            continue
        style = ""
        if key == "verdict":
            style = "bold green" if summary[key] == "converged" else "bold red"
        t.add_row(label, format_value(key, summary[key]), style=style)
    return t


def _fmt(v, fmt=".1f", unit=""):
    import math

    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{format(v, fmt)}{unit}"


def roa_tables(state, title_suffix: str = "") -> list[Table]:
    """The region-of-attraction table of a sweep, and convergence probabilities where seeds > 1."""
    from .sweep import OFFSET_KEY, roa_table_rows

    rows = roa_table_rows(state)
    spec = state.spec
    keys = [k for k in spec.axes if k != OFFSET_KEY]
    has_off = OFFSET_KEY in spec.axes
    tables = []
    t = Table(title=f"region of attraction (initial offset, m){title_suffix}", header_style="bold",
              caption="region: the contiguous converged offsets around the smallest |offset|; "
                      "fails: the nearest failing grid offsets; TV: total variation of beta (converged cases)")
    for k in keys:
        t.add_column(k.rsplit(".", 1)[-1])
    if not keys:
        t.add_column("case")
    if has_off:
        t.add_column("region", justify="center")
        t.add_column("fails", justify="center")
        t.add_column("refined", justify="center")
    t.add_column("conv.", justify="right")
    t.add_column("settling", justify="right")
    t.add_column("TV", justify="right")
    for r in rows:
        cells = [str(v) for v in r["config"].values()] or ["base"]
        if has_off:
            g, ref = r["roa_grid"], r["roa_refined"]
            if g is None:
                cells += ["none", "-", "-"]
            else:
                lo, hi, below, above = g
                cells.append(f"[{lo:g}, {hi:g}]")
                cells.append(f"{'-' if below is None else format(below, 'g')} / {'-' if above is None else format(above, 'g')}")
                cells.append("-" if ref is None or ref[:2] == g[:2] else f"[{ref[0]:g}, {ref[1]:g}]")
        share = f"{r['converged_share'] * 100:.0f}% of {r['cases']}"
        if r["errors"]:
            share += f", {r['errors']} err"
        cells += [share, _fmt(r["median_settling_time_s"], ".1f", " s"), _fmt(r["median_tv_beta_rad"], ".1f")]
        t.add_row(*cells)
    tables.append(t)
    if spec.seeds > 1 and has_off:
        p = Table(title="convergence probability per initial offset (m)", header_style="bold")
        for k in keys:
            p.add_column(k.rsplit(".", 1)[-1])
        offs = sorted({o for r in rows for o in r["probability"]})
        for o in offs:
            p.add_column(f"{o:g}", justify="right")
        for r in rows:
            p.add_row(*[str(v) for v in r["config"].values()], *[_fmt(r["probability"].get(o), ".2f") for o in offs])
        tables.append(p)
    return tables
