"""The files a sweep depends on besides its scenario (vehicle files, sea-floor profiles): their
full text is stored in the sweep file, and ``--resume`` refuses to go on when one changed.

Measured on 0.1: a sweep interrupted, its vehicle file edited and then resumed exited 0 with
its cases run on two different vehicles.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class InputFile:
    """One input file: its role, the name the scenario gives it, its bytes' SHA-256 and its text."""

    role: str
    name: str
    sha256: str
    text: str


def read_input(role: str, name: str, path: Path) -> InputFile:
    """Read an input file (already validated, so readable and UTF-8)."""
    data = Path(path).read_bytes()
    return InputFile(role, name, hashlib.sha256(data).hexdigest(), data.decode("utf-8", "replace"))


def scenario_inputs(sc, base_dir: Path) -> list[InputFile]:
    """The vehicle file and the sea-floor profile a scenario reads (none for the defaults)."""
    from ..runner import named_inputs

    return [read_input(role, name, path) for role, name, path in named_inputs(sc, base_dir)]


def inputs_json(inputs) -> str:
    """The identity of the inputs (role, name, SHA-256), as stored in the file's attributes."""
    return json.dumps(sorted([i.role, i.name, i.sha256] for i in inputs))


def changed_inputs(stored: str | None, current) -> list[str]:
    """What differs between the stored identity (:func:`inputs_json`) and the current inputs, one
    phrase per file; a file written before inputs were stored (``None``) cannot be checked and
    is taken as is."""
    if stored is None:
        return []
    try:
        old = {(r, n): h for r, n, h in json.loads(stored)}
    except (ValueError, TypeError):
        return ["the stored list of input files is damaged"]
    new = {(i.role, i.name): i.sha256 for i in current}
    out = []
    for role, name in sorted(old.keys() | new.keys()):
        if (role, name) not in new:
            out.append(f"{role} {name} is no longer used")
        elif (role, name) not in old:
            out.append(f"{role} {name} is new")
        elif old[(role, name)] != new[(role, name)]:
            out.append(
                f"{role} {name} was edited (SHA-256 {old[(role, name)][:12]}... is now {new[(role, name)][:12]}...)"
            )
    return out


def write_inputs(f, inputs) -> None:
    """Store each input's full text in the group ``inputs`` (one string dataset per file, with its
    role, name and SHA-256 as attributes)."""
    import h5py

    g = f.create_group("inputs")
    g.attrs["long_name"] = "full text of every file the sweep read besides its scenario"
    for k, i in enumerate(sorted(inputs, key=lambda i: (i.role, i.name))):
        d = g.create_dataset(f"{k:03d}", data=i.text, dtype=h5py.string_dtype("utf-8"))
        d.attrs["role"], d.attrs["name"], d.attrs["sha256"] = i.role, i.name, i.sha256
