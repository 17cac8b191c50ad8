"""The ``auvsim tune`` command's work (the Typer command in :mod:`auvsim.app.cli` only passes its
options): checks, ``--dry-run``, ``--export``, the study with its progress bars, the front."""

from __future__ import annotations

import os
from pathlib import Path


def _fmt_s(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


def tune_command(
    *,
    scenario,
    output,
    trials,
    params,
    objectives,
    offsets,
    resolution,
    sampler,
    seed,
    workers,
    dask,
    resume,
    force,
    dry_run,
    export,
    export_to,
    quiet,
    allow_long,
    out,
    err,
    bad_input,
) -> None:
    from ...core.textsafe import markup_safe
    from ..builtin import resolve
    from ..sweep.executors import max_workers
    from .spec import OBJECTIVES, load_tune

    problems = []
    if workers is not None and not 1 <= workers <= max_workers():
        problems.append(
            f"--workers: expected a whole number from 1 to {max_workers()} (4 x the cores, at most 256), got {workers}"
        )
    if workers is not None and dask is not None:
        problems.append("--workers and --dask: give one or the other")
    if resume and force:
        problems.append("--resume and --force: give one or the other")
    if export_to is not None and export is None:
        problems.append("--export-to: the file --export writes; give --export N too")
    if export is not None and (dry_run or resume or force):
        problems.append("--export: writes a trial's scenario and runs nothing; leave out --dry-run, --resume, --force")
    if problems:
        raise bad_input(problems)
    path = resolve(scenario)
    spec = load_tune(path, params, objectives, offsets, resolution, trials, seed, sampler)
    name = spec.base.get("name") if isinstance(spec.base.get("name"), str) else path.stem
    study_path = output if output is not None else Path("results") / f"{name}-tune.db"

    if export is not None:
        from .report import export_trial

        text = export_trial(spec, study_path, export)
        if export_to is None:
            import sys

            sys.stdout.write(text)
        else:
            from ...results.runfile import check_output_path
            from ..report.render import write_atomic

            check_output_path(export_to, force=False, force_name="another --export-to")
            write_atomic(export_to, text.encode("utf-8"))
            err.print(markup_safe(f"trial {export}'s scenario -> {export_to}"), highlight=False, soft_wrap=True)
        return

    n_workers = workers or os.cpu_count() or 1
    if dry_run:
        from .study import cost_estimate

        if not quiet:  # the estimate times one run here: its kernels may compile first
            from ..runner import announce_compile

            announce_compile(err.console, {str(spec.base.get("controller", {}).get("model", ""))})
        est = cost_estimate(spec, n_workers, study_path if resume else None)
        lines = [
            f"tune {spec.source}: {est['trials']} trials to run, {len(spec.params)} parameters "
            f"({'; '.join(p.describe() for p in spec.params)}), objectives {', '.join(spec.objectives)}",
            f"a trial: {est['cases_per_trial']} cases ({est['grid_cases']} on the offset grid, up to "
            f"{est['refine_cases']} bisecting the region's edges to {spec.resolution_m:g} m), about "
            f"{_fmt_s(est['trial_s'])} on {n_workers} workers"
            + (" (estimated for local workers: the cluster's are its own)" if dask is not None else ""),
            f"the study: about {_fmt_s(est['total_s'])} ({est['trials']} x {_fmt_s(est['trial_s'])}; by "
            f"{est['basis']})",
        ]
        for line in lines:
            out.print(markup_safe(line), highlight=False, soft_wrap=True)
        return

    from ..sweep.executors import DaskExecutor, LocalExecutor
    from .study import Progress, check_study_file, run_tune

    check_study_file(spec, study_path, resume, force)  # before any bar: a file that cannot take the study is one line

    executor = DaskExecutor(dask) if dask else LocalExecutor(n_workers)
    if quiet:
        counts = run_tune(spec, study_path, executor, resume, force, allow_long)
    else:
        from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
        from rich.progress import Progress as Bars

        from ..runner import announce_compile

        announce_compile(err.console, {str(spec.base.get("controller", {}).get("model", ""))})
        with Bars(
            TextColumn("[bold]{task.description}[/]"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[what]}"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            TextColumn("{task.fields[best]}"),
            console=err.console,
            transient=True,
        ) as bars:
            study_task = bars.add_task("study", total=None, what="trials", best="")
            trial_task = bars.add_task("trial", total=None, what="cases", best="")

            def on_study(done, total, best):
                text = ", ".join(
                    f"{'max' if OBJECTIVES[o][0] == 'maximize' else 'min'} {o} {v:.3g} {OBJECTIVES[o][1]}"
                    for o, v in best.items()
                )
                bars.update(study_task, completed=done, total=total, best=markup_safe(f"best: {text}" if text else ""))

            def on_trial(number, done, total):
                bars.update(trial_task, description=f"trial {number}", completed=done, total=total)

            counts = run_tune(
                spec, study_path, executor, resume, force, allow_long, Progress(study=on_study, trial=on_trial)
            )
    from .report import front_table, load_front

    front = load_front(study_path)
    caption, header, rows = front_table(front)
    from rich.table import Table

    t = Table(title=markup_safe(f"{caption}  ->  {study_path}"), header_style="bold")
    for i, h in enumerate(header):
        t.add_column(markup_safe(h), justify="left" if i == 0 else "right")
    for r in rows:
        t.add_row(*map(markup_safe, r))
    out.print(t)
    say = (
        f"this run: {counts['run']} trials finished, {counts['failed']} failed"
        + (f" ({counts['resumed']} resumed where an interrupted tune left them)" if counts["resumed"] else "")
        + f"; the study holds {counts['total']} trials; auvsim report {study_path} draws the front"
    )
    err.print(f"[bold]note:[/] {markup_safe(say)}", highlight=False, markup=True, soft_wrap=True)
