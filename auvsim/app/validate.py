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
    """"vehicle" when the mapping ``data`` is a vehicle model's parameter file, else "scenario"."""
    return "scenario" if vehicle_model_of(data) is None else "vehicle"


def validate_file(path: Path) -> tuple[list[str], str]:
    """The problems of one file (empty: valid) and what it was taken for ("scenario" or "vehicle")."""
    from ..scenario import parse_yaml, read_text

    path = Path(path)
    try:
        data = parse_yaml(read_text(path), str(path))
    except ScenarioError as exc:
        return exc.problems, "scenario"
    model = vehicle_model_of(data)
    if model is not None:  # a vehicle model's parameter file, checked by the model's own loader
        from ..vehicle import VehicleError
        from ..vehicle.models import VEHICLES

        try:
            VEHICLES[model].load(str(path.resolve()))
        except VehicleError as exc:
            return exc.problems, "vehicle"
        return [], "vehicle"
    from ..scenario import load_with_origin as load_scenario
    from ..loop.system import check

    try:
        sc = load_scenario(path)
        check(sc, path.parent, str(path))
    except ScenarioError as exc:
        return exc.problems, "scenario"
    return [], "scenario"


def json_schema(kind: str = "scenario") -> dict:
    """The JSON Schema of scenario files (``kind`` "scenario", from the registered sea floors and
    controllers) or of vehicle files ("vehicle")."""
    if kind == "scenario":
        from ..scenario import scenario_model

        schema = scenario_model().model_json_schema()
        schema["title"] = "auvsim scenario"
        schema["properties"]["sweep"] = {
            "type": "object", "additionalProperties": False,
            "description": "the axes of `auvsim sweep` (the command line overrides them)",
            "properties": {"offsets": {"description": "initial offsets [m]: START:STOP:STEP or a list",
                                       "anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "number"}}]},
                           "set": {"type": "object", "description": "dotted scenario key -> list of values"},
                           "seeds": {"type": "integer", "minimum": 1, "description": "repetitions per case"}}}
        schema["properties"]["tune"] = {
            "type": "object", "additionalProperties": False,
            "description": "what `auvsim tune` searches and against what (the command line overrides it); default none",
            "properties": {
                "params": {"type": "object", "description": "dotted scenario key -> [LOW, HIGH], [LOW, HIGH, log], "
                                                            "{low, high, log} or {choices: [...]}; default the weights "
                                                            "weights.mode reads"},
                "objectives": {"type": "array", "items": {"enum": ["region", "settling", "oscillation", "effort"]},
                               "description": "objectives of the search; default region, settling, oscillation"},
                "offsets": {"description": "each trial's region sweep [m]: START:STOP:STEP or a list; default -40:150:10",
                            "anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "number"}}]},
                "resolution": {"type": "number", "exclusiveMinimum": 0,
                               "description": "the region's edges are bisected to this [m]; default 1"},
                "trials": {"type": "integer", "minimum": 1, "description": "trials of the study; default 20"},
                "seed": {"type": "integer", "minimum": 0, "description": "the sampler's seed; default 0"},
                "sampler": {"enum": ["nsga2", "tpe"], "description": "optuna's sampler; default nsga2"}}}
    elif kind == "vehicle":
        from ..vehicle import VehicleSpec

        schema = VehicleSpec.model_json_schema()
        schema["title"] = "auvsim vehicle"
    else:
        raise ValueError(f"kind: expected 'scenario' or 'vehicle', got {kind!r}")
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return schema
