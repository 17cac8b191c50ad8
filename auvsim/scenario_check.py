"""What a scenario file's problems say: owns the wording of every problem a scenario mapping can
have (pydantic's errors turned into ``source: dotted.key: message`` with the key's unit, the
nearest valid key, the registered model a key belongs to: :func:`validation_problems`) and the
checks across keys (:func:`combination_problems`). :mod:`auvsim.scenario` validates; this module
words what it found.
"""

from __future__ import annotations

import math

from .estimation import ESTIMATORS
from .mpc import CONTROLLERS
from .seafloor import FLOORS

# the blocks chosen from a registry: block -> (registry, the key that names the choice)
UNIONS = {"seafloor": (FLOORS, "model"), "estimator": (ESTIMATORS, "kind"), "controller": (CONTROLLERS, "model")}

# top-level keys whose value may be a string standing for a mapping with one key, and the
# mapping's model name (pydantic's name of that member of the union)
SHORTHANDS = {"vehicle": "file"}
SHORTHAND_FORMS = {"vehicle": "VehicleRef"}


def tagged(entries) -> bool:
    """True if the registered models form a tagged union (whose errors name the member)."""
    return len(entries) > 1


def tags(entries) -> str:
    names = [repr(n) for n in entries]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]


def _num(data, *path, bad=frozenset()):
    """A numeric value at ``path`` of the raw mapping, or the schema default, or None
    (also None when the field itself failed validation: its error is reported already)."""
    if path in bad:
        return None
    d = data
    for p in path:
        if not isinstance(d, dict) or p not in d:
            return _DEFAULTS.get(path)
        d = d[p]
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d):
        return None
    return float(d)


_DEFAULTS = {("reference", "altitude_m"): 50.0, ("duration_s",): 250.0, ("dt_s",): 0.2}


def combination_problems(data: dict, bad: frozenset = frozenset()) -> list[str]:
    """Checks across keys, run on the raw mapping so that they are reported together with
    field errors (pydantic would skip a model validator when any field fails).
    ``bad``: locations (tuples of keys) whose own validation failed."""
    problems = []

    def num(*path):
        return _num(data, *path, bad=bad)

    ref = num("reference", "altitude_m")
    off = num("initial", "offset_m")
    if ref is not None and ref > 0 and off is not None and off <= -ref:
        problems.append(
            f"initial.offset_m: {off:g} m puts the vehicle at or below the floor "
            f"(reference.altitude_m is {ref:g}); it must be greater than {-ref:g}"
        )
    amin = num("controller", "state_bounds", "altitude_min_m")
    if ref is not None and amin is not None and amin >= ref:
        problems.append(
            f"controller.state_bounds.altitude_min_m: {amin:g} m must be below reference.altitude_m ({ref:g} m)"
        )
    dur, dt = num("duration_s"), num("dt_s")
    if dur is not None and dt is not None and dur > 0 and dt > 0:
        if dur < dt:
            problems.append(f"duration_s: {dur:g} s is shorter than one step (dt_s is {dt:g} s)")
        elif dur / dt > 5e6:
            problems.append(f"duration_s: {dur:g} s at dt_s {dt:g} s is more than 5,000,000 steps")
    return problems


# the unit a key's name ends with (docs: SI units, the unit in the name)
UNIT_SUFFIXES = (("_radps", "rad/s"), ("_rad", "rad"), ("_mps", "m/s"), ("_m", "m"), ("_s", "s"))
_RANGE_ERRORS = ("less_than", "less_than_equal", "greater_than", "greater_than_equal")


def _unit_hint(loc, err, msg: str) -> str:
    """``msg`` with what a value in the key's unit looks like: a number given with a unit
    ("20s": write the number alone, in seconds), a number outside the range of a key in radians
    that reads as degrees (30: 0.5236 rad)."""
    import math
    import re

    key = str(loc[-1]) if loc else ""
    unit = next((u for sfx, u in UNIT_SUFFIXES if key.endswith(sfx)), None)
    if unit is None:
        return msg
    v = err.get("input")
    names = {"s": "seconds", "m": "metres", "rad": "radians", "m/s": "m/s", "rad/s": "rad/s"}
    if isinstance(v, str) and re.fullmatch(r"\s*[-+]?[0-9.]+(e[-+]?[0-9]+)?\s*[a-zA-Z/°]+\s*", v):
        number = re.match(r"\s*([-+]?[0-9.]+(e[-+]?[0-9]+)?)", v).group(1)
        return f"{msg}; the key is in {names[unit]}: write the number alone ({number})"
    if (
        err["type"] in _RANGE_ERRORS
        and unit in ("rad", "rad/s")
        and isinstance(v, (int, float))
        and not isinstance(v, bool)
        and 1.0 < abs(v) <= 360.0
    ):
        return f"{msg}; the key is in {names[unit]}: {v:g} deg is {math.radians(v):.4g} {unit}"
    if err["type"] in _RANGE_ERRORS:
        return f"{msg} (the key is in {names[unit]})"
    return msg


def _model_in(annotation):
    """The pydantic model an annotation holds (``X``, ``X | None``, ``Annotated[X, ...]``), or None."""
    import typing

    from pydantic import BaseModel

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        m = _model_in(arg)
        if m is not None:
            return m
    return None


def _keys_at(loc, data, model) -> list[str]:
    """The valid keys of the block at ``loc`` (a path of keys from the top of ``model``, the scenario
    model; a registry's block: the chosen model's keys), or [] where it cannot be told."""
    d = data
    for i, part in enumerate(loc):
        if i == 0 and part in UNIONS:
            entries, tag = UNIONS[part]
            chosen = d.get(part, {}).get(tag) if isinstance(d.get(part), dict) else None
            model = getattr(entries.get(chosen), "spec", None) if chosen in entries else None
        else:
            field = getattr(model, "model_fields", {}).get(part)
            model = None if field is None else _model_in(field.annotation)
        if model is None:
            return []
        d = d.get(part, {}) if isinstance(d, dict) else {}
    return list(model.model_fields)


def _unknown_key(loc, data, model) -> str:
    """The message of a key the chosen model does not have: "unknown key" with the nearest valid
    key ("did you mean ..."), or which registered models of the block have it (a key of model
    'ltv' given with model 'lti')."""
    import difflib

    if len(loc) == 2 and loc[0] in UNIONS and isinstance(data.get(loc[0]), dict):  # a key of the block itself
        entries, tag = UNIONS[loc[0]]
        chosen = data[loc[0]].get(tag)
        owners = [
            name for name, e in entries.items() if name != chosen and loc[1] in getattr(e.spec, "model_fields", {})
        ]
        if owners:
            return f"unknown key for {tag} {chosen!r}; it is a key of {tag} {tags(dict.fromkeys(owners))}"
    if [str(p) for p in loc] == ["sweep"]:
        return "a section of auvsim sweep's scenario files (auvsim sweep FILE reads it; a single run does not)"
    try:
        keys = _keys_at([str(p) for p in loc[:-1]], data, model)
    except Exception:  # noqa: BLE001 - a hint only: never in the way of the message itself
        keys = []
    near = difflib.get_close_matches(str(loc[-1]), keys, n=1, cutoff=0.6) if loc else []
    return f"unknown key; did you mean {near[0]!r}?" if near else "unknown key"


def _fmt_loc(loc) -> str:
    return ".".join(str(p) for p in loc) if loc else "<top>"


def validation_problems(errors, data: dict, source: str, model) -> tuple[list[str], set]:
    """The problems of pydantic's ``errors`` (of ``model``, the scenario model, validating ``data``)
    as ``source: dotted.key: message``, in pydantic's order, and the locations that failed."""
    problems = []
    bad = set()
    for err in errors:
        loc = list(err["loc"])
        if loc and loc[0] in UNIONS and len(loc) > 1 and tagged(UNIONS[loc[0]][0]):
            del loc[1]  # the member of the discriminated union: not a key of the file
        elif loc and loc[0] in SHORTHANDS and len(loc) > 1 and loc[1] in ("str", SHORTHAND_FORMS[loc[0]]):
            # a key that is a string or a mapping (vehicle: default | {model, file, ...}): only the
            # complaints of the form the file used, without the form's name
            if (loc[1] == "str") == isinstance(data.get(loc[0]), dict):
                continue
            del loc[1]
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = _unknown_key(loc, data, model)
        elif err["type"] == "missing":
            msg = "required key is missing"
        elif err["type"] == "value_error":
            msg = msg.removeprefix("Value error, ")
        elif err["type"] == "union_tag_invalid":
            loc.append(UNIONS[loc[0]][1])
            msg = f"Input should be {tags(UNIONS[loc[0]][0])}"
        elif err["type"] == "union_tag_not_found":
            loc.append(UNIONS[loc[0]][1])
            msg = "required key is missing"
        msg = _unit_hint(loc, err, msg)
        bad.add(tuple(str(p) for p in loc))
        problems.append(f"{source}: {_fmt_loc(loc)}: {msg}")
    return problems, bad
