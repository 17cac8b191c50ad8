"""``auvsim run``: owns the command that runs scenarios one after another, each to its HDF5 file
and a summary table (the work is :func:`auvsim.app.runner.run_scenario_file`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..guard import BadInput, err, guard, out
from ..options import AllowLong, Debug, Force, Quiet, complete_set


def run(
    scenarios: Annotated[
        list[str],
        typer.Argument(
            help="Scenario YAML file(s), or shipped scenarios by name "
            "(paper/fig6; auvsim scenarios lists them); each is run in turn.",
            show_default=False,
            metavar="SCENARIO...",
        ),
    ],
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="HDF5 results file [default: results/<scenario name>.h5].")
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help=(
                "KEY=V sets a scenario key by dotted name for this run (the keys of sweep --set, one value); "
                "repeatable; recorded in the results file."
            ),
            metavar="KEY=V",
            autocompletion=complete_set,
        ),
    ] = None,
    force: Force = False,
    quiet: Quiet = False,
    allow_long: AllowLong = False,
    debug: Debug = False,
):
    """Run closed-loop simulations: HDF5 results and a summary table per scenario."""
    from ..runner import run_scenario_file

    def go():
        if output is not None and len(scenarios) > 1:
            raise BadInput(
                [
                    f"--output: one output file for {len(scenarios)} scenarios; give one scenario, "
                    "or leave --output out (each goes to results/<name>.h5)"
                ]
            )
        sets = {}
        if set_:
            from ..sweep.spec import parse_run_sets  # the sweep's parser of --set (imported only when given)

            sets = parse_run_sets(set_)
        from ...core.textsafe import markup_safe
        from ..builtin import resolve
        from ..tables import summary_table

        files = [resolve(s) for s in scenarios]  # a file, or a shipped scenario's name (paper/fig6)
        for scenario in files:
            summary, path = run_scenario_file(
                scenario,
                output,
                force,
                progress_console=None if quiet else err.console,
                allow_long=allow_long,
                sets=sets,
            )
            out.print(summary_table(summary, title=markup_safe(f"{summary['_name']}  ->  {path}")))

    guard(go, debug)
