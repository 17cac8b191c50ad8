"""Rich tables of summary figures (shared by run, sweep and report)."""

from __future__ import annotations

from rich.table import Table

from .metrics import FIELDS, format_value


def summary_table(summary: dict, title: str = "") -> Table:
    t = Table(title=title, show_header=True, header_style="bold")
    t.add_column("figure")
    t.add_column("value", justify="right")
    for key, (label, _unit, _fmt) in FIELDS.items():
        if key not in summary:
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
