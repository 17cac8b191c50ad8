"""``auvsim validate``: scenario and vehicle files checked without running them.

A file is taken for a vehicle file when its top-level keys are those of a vehicle
(:class:`auvsim.vehicle.VehicleSpec`) rather than of a scenario; everything
:func:`auvsim.system.check` would refuse (vehicle file, floor profile, trim) is checked too.
"""

from __future__ import annotations

from pathlib import Path

from .errors import ScenarioError


def file_kind(data) -> str:
    """"vehicle" when most top-level keys of the mapping ``data`` are vehicle keys, else "scenario"."""
    from .scenario import _ScenarioFields
    from .vehicle import VehicleSpec

    if not isinstance(data, dict):
        return "scenario"
    keys = set(map(str, data))
    veh, scen = len(keys & set(VehicleSpec.model_fields)), len(keys & set(_ScenarioFields.model_fields))
    return "vehicle" if veh > scen else "scenario"


def validate_file(path: Path) -> tuple[list[str], str]:
    """The problems of one file (empty: valid) and what it was taken for ("scenario" or "vehicle")."""
    from .scenario import parse_yaml, read_text

    path = Path(path)
    try:
        data = parse_yaml(read_text(path), str(path))
    except ScenarioError as exc:
        return exc.problems, "scenario"
    if file_kind(data) == "vehicle":
        from .vehicle import VehicleError, vehicle_from_dict

        try:
            vehicle_from_dict(data, str(path))
        except VehicleError as exc:
            return exc.problems, "vehicle"
        return [], "vehicle"
    from .api import load_scenario
    from .system import check

    try:
        sc = load_scenario(path)
        check(sc, path.parent, str(path))
    except ScenarioError as exc:
        return exc.problems, "scenario"
    return [], "scenario"
