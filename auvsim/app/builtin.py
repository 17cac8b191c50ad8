"""The scenarios that ship with auvsim (the repository's ``scenarios/``; inside an installed
wheel, ``auvsim/_data/scenarios``), found by name from any directory: ``auvsim run paper/fig6``
runs ``paper/fig6_ltv_sdw_50m.yaml``; ``auvsim scenarios`` lists them.

A name is a path under the scenarios folder without ``.yaml``, or the start of one up to an
underscore (``paper/fig6`` for ``paper/fig6_ltv_sdw_50m``). A file that exists is always taken
as the file: a name is only looked up when no such file exists.
"""

from __future__ import annotations

from pathlib import Path

from ..core.errors import ScenarioError

_PACKAGE = Path(__file__).resolve().parents[1]


def scenarios_dir() -> Path | None:
    """The folder of the shipped scenarios: the checkout's ``scenarios/`` when auvsim runs from
    its source tree (an editable install), else the wheel's copy; None if neither is there."""
    checkout = _PACKAGE.parent
    if (checkout / "pyproject.toml").is_file() and (checkout / "scenarios").is_dir():
        return checkout / "scenarios"
    wheel = _PACKAGE / "_data" / "scenarios"
    return wheel if wheel.is_dir() else None


def builtin_scenarios() -> dict[str, Path]:
    """Every shipped scenario by name (``paper/fig6_ltv_sdw_50m``), sorted."""
    root = scenarios_dir()
    if root is None:
        return {}
    return {p.relative_to(root).with_suffix("").as_posix(): p for p in sorted(root.rglob("*.yaml"))}


def resolve(arg: str | Path) -> Path:
    """The scenario file ``arg`` names: the file itself if it exists, else the shipped scenario
    of that name. Raises ``ScenarioError`` (exit 2) for a name that matches none or several."""
    path = Path(arg)
    if path.exists():
        return path
    name = str(arg).removesuffix(".yaml").removesuffix(".yml").replace("\\", "/")
    known = builtin_scenarios()
    if name in known:
        return known[name]
    hits = [k for k in known if k.startswith(name + "_")] or [k for k in known if k.startswith(name)]
    if len(hits) == 1:
        return known[hits[0]]
    if hits:
        raise ScenarioError([f"{arg}: no such file; it names {len(hits)} shipped scenarios: {', '.join(hits)}"])
    hint = "; auvsim scenarios lists the shipped ones" if known else ""
    raise ScenarioError([f"{arg}: no such file{hint}"])


def description(path: Path) -> str:
    """The ``description`` of a shipped scenario file (one line); without one, its first comment
    line after the schema line (a scenario kept exactly as an issue gave it); else ""."""
    import yaml

    try:
        text = path.read_text(encoding="utf-8")
        data = yaml.safe_load(text)
    except (OSError, yaml.YAMLError):
        return ""
    if isinstance(data, dict) and data.get("description"):
        return str(data["description"])
    for line in text.splitlines():
        if line.startswith("#") and "yaml-language-server" not in line:
            return line.lstrip("# ").strip()
    return ""
