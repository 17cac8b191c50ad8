"""auvsim: model predictive control of an underwater vehicle following the sea floor.

The public API (docs/api.md) is imported lazily, so that ``import auvsim`` stays fast:
:func:`load_scenario`, :func:`make_scenario`, :func:`variant`, :func:`simulate` (a
:class:`Result`), :func:`run_sweep`, :func:`region_maps`, :func:`open_run`, :func:`open_sweep`,
:func:`json_schema`, :class:`Scenario`, :class:`ScenarioError`, :class:`SweepCases`.
"""

__version__ = "0.2.0"

_API = {
    "load_scenario": "api",
    "make_scenario": "api",
    "variant": "api",
    "simulate": "api",
    "Result": "api",
    "run_sweep": "api",
    "region_maps": "api",
    "json_schema": "api",
    "Scenario": "api",
    "ScenarioError": "core.errors",
    "open_run": "results.readers",
    "open_sweep": "results.readers",
    "SweepCases": "results.readers",
}
__all__ = ["__version__", *_API]


def __getattr__(name):
    """The public names, imported on first use."""
    mod = _API.get(name)
    if mod is None:
        raise AttributeError(f"module 'auvsim' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"auvsim.{mod}"), name)
    globals()[name] = value
    return value


def __dir__():
    """The module's names, the lazy public ones included."""
    return sorted(set(globals()) | set(_API))
