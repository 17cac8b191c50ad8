"""How a command's failures reach the user: owns the consoles (``out``, ``err``, made on first use),
:class:`BadInput`, and :func:`guard`, which runs a command's work with its signals deferred and maps
every way it can end to one line and an exit code (:mod:`auvsim.app.cli` lists the codes).

Shared by every command module (:mod:`auvsim.app.commands`) and the ``tune`` command.
"""

from __future__ import annotations

import errno
import signal
from pathlib import Path

import typer

from .startup import EARLY


class _Console:
    """A Rich console made on first use: ``auvsim --help`` and completion never make one (Rich's
    console is about a fifth of the command's start-up time; ``--set`` completion imports only
    ``rich.markup``, for its help text)."""

    def __init__(self, **kw):
        self._kw, self._console = kw, None

    @property
    def console(self):
        """The Rich ``Console`` itself (for Rich objects that need one)."""
        if self._console is None:
            from rich.console import Console

            self._console = Console(emoji=False, **self._kw)
        return self._console

    def __getattr__(self, name):
        return getattr(self.console, name)


err = _Console(stderr=True)
out = _Console()


class BadInput(Exception):
    """Bad command-line options; ``problems`` lists each (exit code 2)."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems


def fail_input(problems: list[str]):
    from ..core.textsafe import markup_safe

    for p in problems:  # messages quote user input: never read them as markup or control sequences
        err.print(f"[bold red]error:[/] {markup_safe(p)}", highlight=False, markup=True, soft_wrap=True)
    raise typer.Exit(2)


def caused_by_interrupt(exc: BaseException) -> bool:
    """A library that wraps a KeyboardInterrupt (e.g. in a SystemError) is still an interrupt."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def say_interrupted(what: str):
    """One line and exit 128 + the signal (130 for Ctrl-C, 143 for SIGTERM)."""
    from ..core import interrupt

    name = interrupt.signal_name()
    err.print(f"[bold red]interrupted[/]{'' if name == 'SIGINT' else f' by {name}'}: {what}", soft_wrap=True)
    raise typer.Exit(interrupt.exit_code()) from None


def name_too_long_message(exc: OSError) -> str:
    """The message of an ``ENAMETOOLONG`` error: the name, and whether a part of it or the whole path
    is beyond the system's limit (:func:`.report.render.name_too_long`)."""
    import os

    from .report.render import name_too_long

    name = exc.filename if exc.filename is not None else exc.filename2
    if name is None:
        return f"a file name is too long ({exc.strerror})"
    return f"{os.fsdecode(name)}: name too long ({name_too_long(Path(os.fsdecode(name))) or exc.strerror})"


def guard(fn, debug: bool, interrupted: str = "nothing was written under the output name"):
    """Run ``fn`` mapping domain errors to exit 2 and anything else to exit 1."""
    from ..core import interrupt
    from ..core.guest import PluginError
    from ..results.runfile import OutputError, ResultsError
    from ..scenario import ScenarioError

    try:
        with interrupt.deferred():
            if EARLY:  # a signal during the start-up: delivered again, now deferred, and the command ends here
                signal.raise_signal(EARLY[0])
                EARLY.clear()
                interrupt.check()
            result = fn()
            if interrupt.requested():  # the signal came after the command's last safe point: its work is whole
                say_interrupted("the command had completed (its files are written)")
            return result
    except ScenarioError as exc:
        fail_input(exc.problems)
    except (OutputError, ResultsError) as exc:
        fail_input([str(exc)])
    except BadInput as exc:
        fail_input(exc.problems)
    except PluginError as exc:  # a plug-in failed in the loop: one line naming it, the call and the step
        from ..core.textsafe import markup_safe

        err.print(f"[bold red]error:[/] {markup_safe(str(exc))}", highlight=False, markup=True, soft_wrap=True)
        raise typer.Exit(1) from None
    except KeyboardInterrupt:
        say_interrupted(interrupted)
    except typer.Exit:
        raise
    except Exception as exc:  # noqa: BLE001 - the one place that turns a bug into exit 1
        if caused_by_interrupt(exc):
            say_interrupted(interrupted)
        if isinstance(exc, OSError) and exc.errno == errno.ENAMETOOLONG:  # a name given (or made from one) is bad input
            fail_input([name_too_long_message(exc)])
        if debug:
            raise
        from ..core.textsafe import markup_safe

        err.print(
            f"[bold red]internal error:[/] {markup_safe(f'{type(exc).__name__}: {exc}')} (run with --debug for a "
            "traceback)",
            highlight=False,
            soft_wrap=True,
        )
        raise typer.Exit(1) from None
