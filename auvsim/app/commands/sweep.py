"""``auvsim sweep``: owns the command's options, their checks against each other, and its progress
bar and tables; the sweep itself is :mod:`auvsim.app.sweep`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..guard import BadInput, err, guard, out
from ..options import AllowLong, Debug, Force, Quiet, complete_set


def sweep(
    scenario: Annotated[
        str,
        typer.Argument(
            help="Base scenario YAML file (may hold a 'sweep:' section), or a shipped scenario by name (paper/fig5).",
            show_default=False,
        ),
    ],
    offsets: Annotated[
        str | None,
        typer.Option("--offsets", help="Initial offsets START:STOP:STEP in m (STOP included when on the grid)."),
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="KEY=V1,V2,... sweeps a scenario key by dotted name; repeatable.",
            metavar="KEY=V1,V2,...",
            autocompletion=complete_set,
        ),
    ] = None,
    seeds: Annotated[
        int | None,
        typer.Option("--seeds", help="Monte Carlo repetitions per case (seeds derived from the scenario seed)."),
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", help="Local worker processes [default: number of cores].")
    ] = None,
    dask: Annotated[
        str | None, typer.Option("--dask", help="Run on an existing Dask cluster, e.g. tcp://HOST:PORT.")
    ] = None,
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="HDF5 file [default: results/<scenario name>-sweep.h5].")
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Complete an interrupted sweep: run only the missing cases.")
    ] = False,
    refine: Annotated[
        bool,
        typer.Option("--refine", help="Bisect each region-of-attraction boundary to --resolution (1 m by default)."),
    ] = False,
    resolution: Annotated[
        list[str] | None,
        typer.Option(
            "--resolution",
            help=(
                "What --refine refines to: R, the offset's resolution in m (default 1); KEY=R for an "
                "initial-state key swept with --set (initial.pitch_rad=0.05) maps the region over the offset "
                "and KEY in two dimensions, refined adaptively. Repeatable, or comma-separated: "
                "--resolution 0.5,initial.pitch_rad=0.05."
            ),
            metavar="R|KEY=R",
        ),
    ] = None,
    refine_regions: Annotated[
        str | None,
        typer.Option(
            "--refine-regions",
            help="Whose boundaries --refine follows: attraction (the default), safe, smooth, comma-separated, or all.",
            metavar="REGIONS",
        ),
    ] = None,
    summary_only: Annotated[
        bool, typer.Option("--summary-only", help="Keep only each case's summary (large sweeps).")
    ] = False,
    force: Force = False,
    quiet: Quiet = False,
    allow_long: AllowLong = False,
    debug: Debug = False,
):
    """Sweep initial offsets and scenario keys; map each controller's region of attraction."""

    def go():
        import os

        from ..sweep import load_sweep, run_sweep
        from ..sweep.executors import DaskExecutor, LocalExecutor, max_workers
        from ..tables import roa_tables

        problems = []
        if workers is not None and not 1 <= workers <= max_workers():
            problems.append(
                f"--workers: expected a whole number from 1 to {max_workers()} (4 x the cores, at most "
                f"256), got {workers}"
            )
        if workers is not None and dask is not None:
            problems.append("--workers and --dask: give one or the other")
        if resume and force:
            problems.append("--resume and --force: give one or the other")
        if resolution and not refine:
            problems.append("--resolution: the resolution that --refine refines to; give --refine too")
        if refine_regions is not None and not refine:
            problems.append("--refine-regions: the regions whose boundaries --refine follows; give --refine too")
        if problems:
            raise BadInput(problems)
        from ..builtin import resolve
        from ..sweep import Resolution, parse_resolution
        from ..sweep.roa2d import REGIONS, parse_regions

        path = resolve(scenario)  # a file, or a shipped scenario's name (paper/fig5)
        spec = load_sweep(path, offsets, set_ or [], seeds)
        follow = parse_regions(refine_regions) if refine_regions is not None else REGIONS[:1]
        res = (
            (parse_resolution(resolution, spec, follow=follow) if resolution else Resolution(follow=follow))
            if refine
            else None
        )
        name = spec.base.get("name") if isinstance(spec.base.get("name"), str) else path.stem
        out_path = output if output is not None else Path("results") / f"{name}-sweep.h5"
        executor = DaskExecutor(dask) if dask else LocalExecutor(workers or os.cpu_count() or 1)
        if quiet:
            state = run_sweep(
                spec, out_path, executor, summary_only, resume, force, refine, allow_long=allow_long, resolution=res
            )
        else:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            from ..runner import announce_compile

            announce_compile(err.console, spec.controller_models())
            with Progress(
                TextColumn("[bold]sweep[/]"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("cases"),
                TextColumn("[red]{task.fields[failures]} not converged[/]"),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=err.console,
                transient=True,
            ) as prog:
                task = prog.add_task("sweep", total=None, failures=0)
                state = run_sweep(
                    spec,
                    out_path,
                    executor,
                    summary_only,
                    resume,
                    force,
                    refine,
                    progress=lambda d, t, f: prog.update(task, completed=d, total=t, failures=f),
                    allow_long=allow_long,
                    resolution=res,
                )
        from ...core.textsafe import markup_safe

        for table in roa_tables(state, title_suffix=markup_safe(f"  ->  {out_path}"), resolution=res):
            out.print(table)
        for note in state.notes:
            err.print(f"[bold]note:[/] {markup_safe(note)}", highlight=False, markup=True, soft_wrap=True)

    guard(
        go, debug, interrupted="the finished cases are kept; run the same command with --resume to complete the sweep"
    )
