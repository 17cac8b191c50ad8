"""The ``auvsim tune`` command: its Typer options (:func:`register`, called by :mod:`auvsim.app.cli`
with the command line's shared pieces) and its work: the checks, ``--dry-run``, ``--export``, the
study with its progress bars (the study's, and one per trial running), the front."""

import os  # no "from __future__ import annotations": Typer reads the options' annotations, which name this

# function's arguments (complete_set, allow_long_help), when the command is built
from pathlib import Path
from typing import Annotated

import typer


def register(app, *, guard, bad_input, out, err, complete_set, allow_long_help: str) -> None:
    """Add ``auvsim tune`` to the Typer ``app``: ``guard(fn, debug, interrupted=...)`` runs the
    command (exit codes, signals), ``bad_input(problems)`` is the exception of bad options,
    ``out``/``err`` the consoles, ``complete_set`` the completion of scenario keys."""

    @app.command()
    def tune(
        scenario: Annotated[
            str,
            typer.Argument(
                help="Scenario YAML file (may hold a 'tune:' block), or a shipped scenario by name (paper/fig7).",
                show_default=False,
            ),
        ],
        output: Annotated[
            Path | None,
            typer.Option(
                "--output",
                "-o",
                help=(
                    "The study's SQLite file [default: results/<scenario name>-tune.db]; "
                    "each trial's sweep goes to OUT.trials/."
                ),
            ),
        ] = None,
        trials: Annotated[
            int | None,
            typer.Option(
                "--trials",
                help="Trials in the study (finished or failed; a resumed study goes on to this many) [default: 20].",
            ),
        ] = None,
        param: Annotated[
            list[str] | None,
            typer.Option(
                "--param",
                help=(
                    "A searched scenario key: KEY=LOW:HIGH[:log] or KEY=V1,V2,...; repeatable "
                    "[default: the weights the scenario's weights.mode reads]."
                ),
                metavar="KEY=LOW:HIGH[:log]",
                autocompletion=complete_set,
            ),
        ] = None,
        objectives: Annotated[
            str | None,
            typer.Option(
                "--objectives",
                help="Comma-separated: region, settling, oscillation, effort [default: region,settling,oscillation].",
            ),
        ] = None,
        offsets: Annotated[
            str | None,
            typer.Option("--offsets", help="Each trial's region sweep START:STOP:STEP in m [default: -40:400:20]."),
        ] = None,
        resolution: Annotated[
            float | None,
            typer.Option("--resolution", help="The region's edges are bisected to this many m [default: 1]."),
        ] = None,
        sampler: Annotated[
            str | None,
            typer.Option("--sampler", help="optuna's multi-objective sampler: nsga2 or tpe [default: nsga2]."),
        ] = None,
        seed: Annotated[
            int | None,
            typer.Option(
                "--seed",
                help="The sampler's seed: the same seed gives the same trials, on any workers [default: 0].",
            ),
        ] = None,
        workers: Annotated[
            int | None, typer.Option("--workers", help="Local worker processes [default: number of cores].")
        ] = None,
        scheduler: Annotated[
            str | None,
            typer.Option(
                "--scheduler", help="Run the cases on an existing Dask cluster: its scheduler, e.g. tcp://HOST:PORT."
            ),
        ] = None,
        dask: Annotated[str | None, typer.Option("--dask", hidden=True, help="--scheduler's other name.")] = None,
        resume: Annotated[
            bool, typer.Option("--resume", help="Go on with the study of OUT: no finished trial runs again.")
        ] = False,
        force: Annotated[bool, typer.Option("--force", help="Replace the study of OUT.")] = False,
        dry_run: Annotated[
            bool,
            typer.Option(
                "--dry-run", help="Print the cases of a trial and an estimate of the study's time; run nothing."
            ),
        ] = False,
        export: Annotated[
            int | None,
            typer.Option(
                "--export",
                help="Write the scenario with trial N's values (of the study OUT) and run nothing.",
                metavar="N",
            ),
        ] = None,
        export_to: Annotated[
            Path | None, typer.Option("--export-to", help="The file --export writes [default: standard output].")
        ] = None,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")] = False,
        allow_long: Annotated[bool, typer.Option("--allow-long", help=allow_long_help)] = False,
        debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks of internal errors.")] = False,
    ):
        """Search the controller's weights for the region of attraction, settling and smoothness: a Pareto front."""

        def go():
            if scheduler is not None and dask is not None:
                raise bad_input(["--scheduler and --dask: the same option; give it once"])
            tune_command(
                scenario=scenario,
                output=output,
                trials=trials,
                params=param or [],
                objectives=objectives,
                offsets=offsets,
                resolution=resolution,
                sampler=sampler,
                seed=seed,
                workers=workers,
                scheduler=scheduler if scheduler is not None else dask,
                resume=resume,
                force=force,
                dry_run=dry_run,
                export=export,
                export_to=export_to,
                quiet=quiet,
                allow_long=allow_long,
                out=out,
                err=err,
                bad_input=bad_input,
            )

        guard(go, debug, interrupted="the finished trials are kept; run the same command with --resume to go on")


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
    scheduler,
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
    if workers is not None and scheduler is not None:
        problems.append("--workers and --scheduler: give one or the other")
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
        from .cost import cost_estimate

        if not quiet:  # the estimate times one run here: its kernels may compile first
            from ..runner import announce_compile

            announce_compile(err.console, {str(spec.base.get("controller", {}).get("model", ""))})
        est = cost_estimate(spec, n_workers, study_path if resume else None)
        lines = [
            f"tune {spec.source}: {est['trials']} trials to run, {len(spec.params)} parameters "
            f"({'; '.join(p.describe() for p in spec.params)}), objectives {', '.join(spec.objectives)}",
            f"a trial: {est['cases_per_trial']} cases ({est['grid_cases']} on the offset grid, up to "
            f"{est['refine_cases']} bisecting the region's edges to {spec.resolution_m:g} m), about "
            f"{_fmt_s(est['trial_s'])} on {n_workers} workers, {est['batch']} trials at once"
            + (" (estimated for local workers: the cluster's are its own)" if scheduler is not None else ""),
            f"the study: about {_fmt_s(est['total_s'])} ({est['trials']} x {_fmt_s(est['trial_s'])}; by "
            f"{est['basis']})",
        ]
        for line in lines:
            out.print(markup_safe(line), highlight=False, soft_wrap=True)
        return

    from ..sweep.executors import DaskExecutor, LocalExecutor
    from .study import check_study_file
    from .trials import Progress, run_tune

    check_study_file(spec, study_path, resume, force)  # before any bar: a file that cannot take the study is one line

    executor = DaskExecutor(scheduler) if scheduler is not None else LocalExecutor(n_workers)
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
            trial_tasks: dict = {}  # a bar per trial running (a batch runs side by side)

            def on_study(done, total, best):
                text = ", ".join(
                    f"{'max' if OBJECTIVES[o][0] == 'maximize' else 'min'} {o} {v:.3g} {OBJECTIVES[o][1]}"
                    for o, v in best.items()
                )
                bars.update(study_task, completed=done, total=total, best=markup_safe(f"best: {text}" if text else ""))

            def on_trial(number, done, total):
                if number not in trial_tasks:
                    trial_tasks[number] = bars.add_task(f"trial {number}", total=None, what="cases", best="")
                bars.update(trial_tasks[number], completed=done, total=total)

            def on_ended(number):
                task = trial_tasks.pop(number, None)
                if task is not None:
                    bars.remove_task(task)

            counts = run_tune(
                spec,
                study_path,
                executor,
                resume,
                force,
                allow_long,
                Progress(study=on_study, trial=on_trial, ended=on_ended),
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
