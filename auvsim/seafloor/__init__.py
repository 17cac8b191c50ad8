"""Sea-floor models, the disturbance of eqs. (13)-(16), and their registry.

A floor model is one module that defines a subclass of
:class:`~auvsim.seafloor.base.SeaFloor`, a pydantic spec for its ``seafloor:``
block (with ``model: Literal["name"]``) and a builder ``(spec, base_dir) ->
SeaFloor``; one :func:`register` line makes it known to the scenario schema and
to the builder. The built-in models share :class:`~auvsim.seafloor.spec.SeaFloorSpec`.
Importing this package loads the specs only; the models (and numba) load when built.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from ..core import registry
from ..core.lazy import lazy_attributes
from .spec import SeaFloorSpec, Sinusoid

FloorModel = registry.Model  # a registered floor model: name, spec, factory ``(spec, base_dir) -> SeaFloor``
FLOORS: dict[str, FloorModel] = {}


def register(name: str, spec: type, build: Callable) -> None:
    """Make a floor model known to the scenario schema and the builder (re-registering a
    name replaces it)."""
    registry.add(FLOORS, FloorModel(name, spec, build))


def build_floor(spec, base_dir):
    """The floor (a :class:`~auvsim.seafloor.base.SeaFloor`) of a validated ``seafloor:`` spec
    (may raise ``ScenarioError``)."""
    return FLOORS[spec.model].factory(spec, base_dir)


def _builtin(module: str, function: str) -> Callable:
    def build(spec, base_dir):
        return getattr(importlib.import_module(f"{__name__}.{module}"), function)(spec, base_dir)

    build.__doc__ = f"``{module}.{function}``, imported when first used."
    return build


register("flat", SeaFloorSpec, _builtin("noise", "build_flat"))
register("filtered_noise", SeaFloorSpec, _builtin("noise", "build_filtered_noise"))
register("profile", SeaFloorSpec, _builtin("profile", "build_profile"))

_LAZY = {
    "SeaFloor": "base",
    "NO_PROFILE": "base",
    "pack_profile": "base",
    "FlatFloor": "noise",
    "FilteredNoiseFloor": "noise",
    "ProfileFloor": "profile",
    "SinusoidFloor": "profile",
    "TableFloor": "profile",
    "read_profile_csv": "profile",
}

__getattr__ = lazy_attributes(__name__, _LAZY)


__all__ = ["FLOORS", "FloorModel", "register", "build_floor", "SeaFloorSpec", "Sinusoid", *_LAZY]
