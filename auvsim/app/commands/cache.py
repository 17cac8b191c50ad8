"""``auvsim cache info|clear``: owns the command group that shows and empties auvsim's caches in
the user's cache directory (what they hold is :mod:`auvsim.app.cache`).
"""

from __future__ import annotations

import typer

from ..guard import err, out

cache_app = typer.Typer(
    no_args_is_help=True,
    help="Show or empty auvsim's caches (compiled kernels, generated "
    "vehicle modules), which live in the user's cache directory (AUVSIM_CACHE_DIR sets it).",
)


@cache_app.command("info")
def cache_info():
    """Where each cache lives, its size and file count."""
    from ..cache import info_lines

    for line in info_lines():
        out.print(line, highlight=False, markup=False, soft_wrap=True)


@cache_app.command("clear")
def cache_clear():
    """Remove the compiled kernels and generated modules of the user cache (the next run compiles again).
    Exit 2 when a file could not be removed (each named), as for a full disk."""
    from ..cache import clear

    said, problems = clear()
    for line in said or ["nothing to clear"]:
        out.print(line, highlight=False, markup=False, soft_wrap=True)
    for p in problems:
        err.print(f"error: {p}", highlight=False, markup=False, soft_wrap=True)
    if problems:
        raise typer.Exit(2)
