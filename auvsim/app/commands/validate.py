"""``auvsim validate``: owns the command that checks scenario and vehicle files without running
them (the checks are :mod:`auvsim.app.validate`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..guard import BadInput, guard, out
from ..options import Debug


def validate(
    files: Annotated[list[Path], typer.Argument(help="Scenario or vehicle YAML files.", show_default=False)],
    debug: Debug = False,
):
    """Check scenario and vehicle files without running them: every problem listed (exit 2), else exit 0."""

    def go():
        from ..validate import validate_file

        problems = []
        for f in files:
            found, kind = validate_file(f)
            problems.extend(found)
            if not found:
                out.print(f"{f}: valid {kind} file", highlight=False, markup=False, soft_wrap=True)
        if problems:
            raise BadInput(problems)

    guard(go, debug)
