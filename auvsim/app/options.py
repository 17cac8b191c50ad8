"""The options several commands share, in one place: owns their types (help text, completion) and
the completion of ``--set KEY=V`` (:func:`complete_set`, the scenario schema's dotted keys,
:func:`set_keys`). Imports typer and the standard library only; the schema is read on completion.
"""

from __future__ import annotations

from typing import Annotated, Literal

import typer

ALLOW_LONG_HELP = "Run even when the estimated work is above the bound (see docs/robustness.md)."

ReportFormat = Literal["html", "md"]  # auvsim report --format (its help and completion show the choices)
SchemaKind = Literal["scenario", "vehicle"]  # auvsim schema KIND

# options of several commands, with the same words everywhere (typer copies each option per command)
Debug = Annotated[bool, typer.Option("--debug", help="Show tracebacks of internal errors.")]
AllowLong = Annotated[bool, typer.Option("--allow-long", help=ALLOW_LONG_HELP)]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")]
Force = Annotated[bool, typer.Option("--force", help="Overwrite an existing output file.")]


def _scalar_members(node: dict, defs: dict) -> list[dict]:
    """The members of a schema node (``$ref``, ``anyOf``/``oneOf`` resolved), flattened."""
    while "$ref" in node:
        node = defs[node["$ref"].rsplit("/", 1)[-1]]
    members = node.get("anyOf") or node.get("oneOf")
    if members:
        return [m for sub in members for m in _scalar_members(sub, defs)]
    return [node]


def set_keys() -> dict[str, tuple[str, list]]:
    """The keys ``sweep --set KEY=...`` can set: every dotted key of the scenario schema
    (:func:`auvsim.app.validate.json_schema`, with the registered controllers, floors, estimators)
    that takes a scalar, mapped to (its description, its fixed values: an enum's, or the registered
    models' names of ``controller.model`` / ``estimator.kind``; [] when free). A key of several
    models with different words takes its block's description. ``sweep:`` and ``tune:`` are not scenario keys."""
    from .validate import json_schema

    schema = json_schema("scenario")
    defs = schema.get("$defs", {})
    keys: dict[str, tuple[str, list]] = {}

    def walk(props: dict, prefix: str, block: str) -> None:
        for name, prop in props.items():
            key = prefix + name
            if key in ("sweep", "tune"):
                continue
            members = _scalar_members(prop, defs)
            scalars = [m for m in members if "properties" not in m and m.get("type") not in ("null", "array", "object")]
            if scalars:
                desc = prop.get("description", "")
                old_desc, values = keys.get(key, (desc, []))
                if old_desc != desc:  # a key of several registered models, each its own words: the block's
                    desc = block
                for m in scalars:
                    values += [v for v in m.get("enum", [m["const"]] if "const" in m else []) if v not in values]
                keys[key] = (desc, values)
            for m in members:
                if "properties" in m:
                    walk(m["properties"], key + ".", prop.get("description", ""))

    walk(schema["properties"], "", "")
    return keys


def _short_help(text: str, width: int = 60) -> str:
    """``text`` on one short line for a completion menu (Typer wraps longer help at the terminal's
    width, and fish would read the wrapped rest as a candidate of its own): cut at a word, the
    closing "default ..." kept."""
    if len(text) <= width:
        return text
    head, sep, tail = text.rpartition("; default ")
    tail = f"; default {tail}" if sep and len(tail) < width // 2 else ""
    cut = text if not tail else head
    cut = cut[: max(width - len(tail) - 3, 10)].rsplit(" ", 1)[0].rstrip(" ,;:(")
    return f"{cut}...{tail}"


def complete_set(incomplete: str) -> list[tuple[str, str]]:
    """Shell completion of ``--set``: the dotted scenario keys as ``KEY=`` (with their
    descriptions), and after ``KEY=`` (or ``KEY=V1,``) the key's fixed values."""
    try:
        keys = set_keys()
    except Exception:  # noqa: BLE001 - completion never fails the shell; no candidates instead
        return []
    from ..core.textsafe import markup_safe  # Typer renders completion help as Rich markup: keep "[s]"

    if "=" in incomplete:
        key, _, vals = incomplete.partition("=")
        desc, values = keys.get(key.strip(), ("", []))
        head, _, last = vals.rpartition(",")
        given = set(head.split(",")) if head else set()
        prefix = f"{key}={head}," if head else f"{key}="
        return [
            (f"{prefix}{v}", markup_safe(_short_help(desc), False))
            for v in map(str, values)
            if v.startswith(last) and v not in given
        ]
    return [
        (f"{k}=", markup_safe(_short_help(desc), False)) for k, (desc, _) in keys.items() if k.startswith(incomplete)
    ]
