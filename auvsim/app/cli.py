"""The ``auvsim`` command: owns the Typer application (its commands registered here, in the order
of ``auvsim --help``), ``--version``, the ``tune`` command, and the console script's entry point
:func:`main`. Each other command is a module of :mod:`auvsim.app.commands`; the options they share
are :mod:`auvsim.app.options`, the mapping of errors to exit codes :mod:`auvsim.app.guard`.

Exit codes: 0 a simulation completed (whatever its verdict), 2 bad input
(scenario, options, output path, a name too long, a damaged results file, a full
disk), 1 an internal error, 3 the command completed and wrote its files but what it
prints could not all be written (a full device, a closed descriptor), 141 the same
because the reader of its output went away (``| head -1``), 128 + the signal when
stopped by SIGINT, SIGTERM or SIGHUP. No traceback unless ``--debug``
(docs/robustness.md, "Exit codes").
"""

from __future__ import annotations

import signal
import sys

# The signals that come before a command defers them are kept for it (:mod:`.startup`): installed
# here, before the slow imports, when this process is the ``auvsim`` command; else by :func:`main`.
from .startup import EARLY as _EARLY
from .startup import defer_start_up as _defer_start_up
from .startup import is_the_command as _is_the_command

if _is_the_command():
    _defer_start_up()

from typing import Annotated  # noqa: E402

import typer  # noqa: E402

from .commands import catalog, report, run, sweep, validate  # noqa: E402
from .commands.cache import cache_app  # noqa: E402
from .guard import BadInput, err, out  # noqa: E402
from .guard import guard as _guard  # noqa: E402
from .options import ALLOW_LONG_HELP, complete_set, set_keys  # noqa: E402

__all__ = ["BadInput", "app", "complete_set", "err", "main", "out", "set_keys"]

app = typer.Typer(
    add_completion=True,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="MPC of an underwater vehicle following the sea floor (LTI / LTV internal models, PIQP).",
)


def _version(value: bool):
    if value:
        from .. import __version__

        out.print(f"auvsim {__version__}")
        raise typer.Exit(0)


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
):
    pass


app.command()(run.run)
app.command()(sweep.sweep)


from .tune.command import register as _register_tune  # noqa: E402 - after what it is given

_register_tune(
    app, guard=_guard, bad_input=BadInput, out=out, err=err, complete_set=complete_set, allow_long_help=ALLOW_LONG_HELP
)


app.command()(report.report)
app.command()(catalog.schema)
app.command()(catalog.scenarios)
app.command()(catalog.vehicles)
app.command()(validate.validate)
app.add_typer(cache_app, name="cache")


def main():  # console-script entry point
    """The ``auvsim`` console script: the command, then its exit code (the module's notes), also when
    what it prints could not be written (:mod:`.stdio`) or a signal came outside its deferral (one
    that defers none, as ``auvsim scenarios``, or after its work)."""
    from . import stdio

    _defer_start_up()
    stdio.guard()
    try:
        app(prog_name="auvsim")
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    if code == 0 and _EARLY:
        name = signal.Signals(_EARLY[0]).name
        err.print(
            f"[bold red]interrupted[/]{'' if name == 'SIGINT' else f' by {name}'}: the command had completed",
            soft_wrap=True,
        )
        code = 128 + _EARLY[0]
    code, say = stdio.finish(code)
    if say:
        from ..core.textsafe import markup_safe

        err.print(f"[bold red]error:[/] {markup_safe(say)}", highlight=False, soft_wrap=True)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
