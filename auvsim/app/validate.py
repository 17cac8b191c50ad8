"""``auvsim validate``: scenario and vehicle files checked without running them.

A file is taken for a vehicle file when its top-level keys are those of a vehicle model's
parameter spec (``VehicleModel.spec``: remus100's :class:`auvsim.vehicle.VehicleSpec`, the DSRV's,
a plug-in's) rather than of a scenario; everything
:func:`auvsim.loop.system.check` would refuse (vehicle file, floor profile, trim) is checked too.
"""

from __future__ import annotations

from pathlib import Path

from ..core.errors import ScenarioError


def vehicle_model_of(data) -> str | None:
    """The vehicle model whose parameter file the mapping ``data`` is (most of its top-level keys
    are that model's ``spec`` fields, more than are scenario keys), or None: a scenario."""
    from ..core import registry
    from ..scenario import _ScenarioFields
    from ..vehicle.models import VEHICLES

    if not isinstance(data, dict):
        return None
    registry.discover()
    keys = set(map(str, data))
    scen = len(keys & set(_ScenarioFields.model_fields))
    best, hits = None, 0
    for m in VEHICLES.values():
        fields = set(getattr(m.spec, "model_fields", {}) or {})
        n = len(keys & fields)
        if n > hits:
            best, hits = m.name, n
    return best if hits > scen else None


def file_kind(data) -> str:
    """ "vehicle" when the mapping ``data`` is a vehicle model's parameter file, else "scenario"."""
    return "scenario" if vehicle_model_of(data) is None else "vehicle"


def validate_file(path: Path) -> tuple[list[str], str]:
    """The problems of one file (empty: valid) and what it was taken for ("scenario" or "vehicle").
    A scenario with a ``sweep:`` section is a sweep's file: the section is checked as ``auvsim
    sweep`` reads it, the rest as the base scenario."""
    from ..scenario import parse_yaml, read_text

    path = Path(path)
    try:
        data = parse_yaml(read_text(path), str(path))
    except ScenarioError as exc:
        return exc.problems, "scenario"
    from ..vehicle.models import VEHICLES

    model = vehicle_model_of(data)
    if model is not None:  # a vehicle model's parameter file, checked by the model's own loader
        return vehicle_problems(VEHICLES[model], path), "vehicle"
    from ..loop.system import check
    from ..scenario import _ScenarioFields
    from ..scenario import load_with_origin as load_scenario

    swept: list[str] = []
    try:
        if isinstance(data, dict) and "sweep" in data:  # a sweep's file: its section, and its base scenario
            from ..scenario import scenario_from_dict, with_origin
            from .sweep.spec import load_sweep

            try:
                load_sweep(path, None, [], None)
            except ScenarioError as exc:
                swept = exc.problems
            base = {k: v for k, v in data.items() if k != "sweep"}
            sc = with_origin(scenario_from_dict(base, str(path)), base, read_text(path), path.parent, str(path))
        else:
            sc = load_scenario(path)
        check(sc, path.parent, str(path))
    except ScenarioError as exc:
        exc.problems[:0] = swept
        # a model that declares no spec cannot be told by its keys: its loader is asked instead
        unspecified = [m for m in VEHICLES.values() if m.spec is None]
        if (
            unspecified
            and isinstance(data, dict)
            and not set(map(str, data)) & (set(_ScenarioFields.model_fields) - {"name"})
        ):
            found = min((vehicle_problems(m, path) for m in unspecified), key=len)  # the model it fits best
            if len(found) < len(exc.problems):
                return found, "vehicle"
        hint = (
            [
                f"{path}: <top>: taken for a scenario; a vehicle file is told by its model's keys "
                f"(VehicleModel(spec=...)), which {', '.join(repr(m.name) for m in unspecified)} do not declare"
            ]
            if unspecified
            else []
        )
        return exc.problems + hint, "scenario"
    return swept, "scenario"


def vehicle_problems(model, path: Path) -> list[str]:
    """The problems of ``path`` as a parameter file of the vehicle ``model`` (its own ``load``):
    its ``file: key: problem`` lines, or the line of the model's code that failed."""
    from ..vehicle import VehicleError
    from ..vehicle.blame import describe

    try:
        model.load(str(Path(path).resolve()), Path(path).resolve().parent)
    except VehicleError as exc:
        return exc.problems
    except Exception as exc:  # noqa: BLE001 - a model's own code failing: named with its line
        said = describe(exc, model, "its load")
        return [f"{path}: {said or f'vehicle model {model.name!r} cannot load it ({type(exc).__name__}: {exc})'}"]
    return []


def json_schema(kind: str = "scenario") -> dict:
    """The JSON Schema of scenario files (``kind`` "scenario", from the registered sea floors and
    controllers) or of vehicle files ("vehicle")."""
    if kind == "scenario":
        from ..scenario import scenario_model

        schema = scenario_model().model_json_schema()
        schema["title"] = "auvsim scenario"
        schema["properties"]["sweep"] = {
            "type": "object",
            "additionalProperties": False,
            "description": "the axes of `auvsim sweep` (the command line overrides them)",
            "properties": {
                "offsets": {
                    "description": "initial offsets [m]: START:STOP:STEP or a list",
                    "anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "number"}}],
                },
                "set": {"type": "object", "description": "dotted scenario key -> list of values"},
                "seeds": {"type": "integer", "minimum": 1, "description": "repetitions per case"},
            },
        }
        schema["properties"]["tune"] = {
            "type": "object",
            "additionalProperties": False,
            "description": "what `auvsim tune` searches and against what (the command line overrides it); default none",
            "properties": {
                "params": {
                    "type": "object",
                    "description": "dotted scenario key -> [LOW, HIGH], [LOW, HIGH, log], "
                    "{low, high, log} or {choices: [...]}; default the weights "
                    "weights.mode reads",
                },
                "objectives": {
                    "type": "array",
                    "items": {"enum": ["region", "settling", "oscillation", "effort"]},
                    "description": "objectives of the search; default region, settling, oscillation",
                },
                "offsets": {
                    "description": "each trial's region sweep [m]: START:STOP:STEP or a list; default -40:150:10",
                    "anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "number"}}],
                },
                "resolution": {
                    "type": "number",
                    "exclusiveMinimum": 0,
                    "description": "the region's edges are bisected to this [m]; default 1",
                },
                "trials": {"type": "integer", "minimum": 1, "description": "trials of the study; default 20"},
                "seed": {"type": "integer", "minimum": 0, "description": "the sampler's seed; default 0"},
                "sampler": {"enum": ["nsga2", "tpe"], "description": "optuna's sampler; default nsga2"},
            },
        }
    elif kind == "vehicle":
        from ..vehicle import VehicleSpec

        schema = VehicleSpec.model_json_schema()
        schema["title"] = "auvsim vehicle"
    else:
        raise ValueError(f"kind: expected 'scenario' or 'vehicle', got {kind!r}")
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return schema
