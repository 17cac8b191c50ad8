"""The domain's one error for bad user input; the CLI turns it into exit code 2."""

from __future__ import annotations


class ScenarioError(Exception):
    """Bad user input; ``problems`` holds one readable line per problem."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems
