"""The errors of bad user input, which the CLI turns into exit code 2: a bad scenario, a results
file that cannot be read, an output that cannot be written. They live at the bottom of the
package so that any layer can raise them."""

from __future__ import annotations


class ScenarioError(Exception):
    """Bad user input; ``problems`` holds one readable line per problem."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems


class ResultsError(Exception):
    """A results file that cannot be read as an auvsim file (bad input, exit code 2)."""


class OutputError(Exception):
    """An output path that cannot be written (bad input, exit code 2)."""
