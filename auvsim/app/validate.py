"""``auvsim validate``: scenario and vehicle files checked without running them.

A file is taken for a vehicle file when its top-level keys are those of a vehicle
(:class:`auvsim.vehicle.VehicleSpec`) rather than of a scenario; everything
:func:`auvsim.loop.system.check` would refuse (vehicle file, floor profile, trim) is checked too.
"""

from __future__ import annotations

from pathlib import Path

from ..core.errors import ScenarioError


def file_kind(data) -> str:
    """"vehicle" when most top-level keys of the mapping ``data`` are vehicle keys, else "scenario"."""
    from ..scenario import _ScenarioFields
    from ..vehicle import VehicleSpec

    if not isinstance(data, dict):
        return "scenario"
    keys = set(map(str, data))
    veh, scen = len(keys & set(VehicleSpec.model_fields)), len(keys & set(_ScenarioFields.model_fields))
    return "vehicle" if veh > scen else "scenario"


def validate_file(path: Path) -> tuple[list[str], str]:
    """The problems of one file (empty: valid) and what it was taken for ("scenario" or "vehicle")."""
    from ..scenario import parse_yaml, read_text

    path = Path(path)
    try:
        data = parse_yaml(read_text(path), str(path))
    except ScenarioError as exc:
        return exc.problems, "scenario"
    if file_kind(data) == "vehicle":
        from ..vehicle import VehicleError, vehicle_from_dict

        try:
            vehicle_from_dict(data, str(path))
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
    elif kind == "vehicle":
        from ..vehicle import VehicleSpec

        schema = VehicleSpec.model_json_schema()
        schema["title"] = "auvsim vehicle"
    else:
        raise ValueError(f"kind: expected 'scenario' or 'vehicle', got {kind!r}")
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return schema
