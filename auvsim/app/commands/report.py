"""``auvsim report``: owns the command that writes a report of run and sweep files (or of a tune
study) and prints its tables; the report itself is :mod:`auvsim.app.report`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..guard import guard, out, say_interrupted
from ..options import Debug, ReportFormat


def report(
    results: Annotated[
        list[Path],
        typer.Argument(
            help="Run or sweep HDF5 files written by auvsim, or the study file of auvsim tune.", show_default=False
        ),
    ],
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="Report folder [default: <first file>-report next to it].")
    ] = None,
    fmt: Annotated[
        ReportFormat, typer.Option("--format", help="html (one self-contained file) or md (Markdown and PNG files).")
    ] = "html",
    open_: Annotated[bool, typer.Option("--open", help="Open the report in a browser.")] = False,
    debug: Debug = False,
):
    """Figures and tables from run and sweep files (the paper's figures, and beyond), or a tune study's front."""

    def go():
        from rich.table import Table

        from ...core.textsafe import markup_safe as escape
        from ..report import write_report
        from ..tables import REGION_COLUMNS
        from ..tune.study import is_study_file

        if len(results) == 1 and is_study_file(results[0]):  # a study of auvsim tune: its front
            from ..tune.report import write_study_report

            target, sections = write_study_report(results[0], output, fmt)
        else:
            target, sections = write_report(list(results), output, fmt)
        for s in sections:
            for caption, header, rows in s.tables:
                t = Table(title=escape(f"{s.title}: {caption}"), header_style="bold")
                sets = {i for i, h in enumerate(header) if h in REGION_COLUMNS}
                for i, h in enumerate(header):  # a region's intervals one per line, never wrapped inside
                    t.add_column(escape(h), justify="left" if i == 0 else "right", no_wrap=i in sets)
                for r in rows:
                    t.add_row(*(escape(x.replace(" + ", "\n") if i in sets else x) for i, x in enumerate(r)))
                out.print(t)
            for n in s.notes:
                if n.startswith("PARTIAL"):
                    out.print(f"[bold red]{escape(n)}[/]", soft_wrap=True)
        n_fig = sum(len(s.figures) for s in sections)
        out.print(escape(f"report: {target} ({n_fig} figures)"), soft_wrap=True)
        from ...core import interrupt

        if interrupt.requested():  # the signal came once the report had its name: it is whole, the command ends 128 + n
            say_interrupted(f"the report was complete before the signal came: {escape(str(target))}")
        if open_:
            import webbrowser

            webbrowser.open(target.resolve().as_uri())

    guard(go, debug, interrupted="nothing was written under the report's name")
