"""What the plug-in registries share: a counter of registry changes (the scenario schema is
rebuilt after a vehicle model, a sea floor, an estimator, a controller or a QP backend is
registered: see the ``register`` functions of :mod:`auvsim.vehicle.models`,
:mod:`auvsim.seafloor`, :mod:`auvsim.estimation`, :mod:`auvsim.mpc` and
:mod:`auvsim.mpc.backends`) and the discovery of installed plug-ins.

An installed distribution adds plug-ins through the entry-point groups of :data:`GROUPS`. An
entry point names a module, whose ``register(...)`` lines run when it is imported, or a function
of no arguments that makes them, e.g. in the plug-in's ``pyproject.toml``::

    [project.entry-points."auvsim.controllers"]
    my_law = "my_package.my_law"

:func:`discover` loads them once per process (the scenario schema asks for it, so the command,
the API and every sweep worker see the same plug-ins). One that fails to load is skipped with
a message on stderr naming it (:data:`failures`); auvsim's own models never depend on it.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass

GROUPS = ("auvsim.vehicles", "auvsim.seafloors", "auvsim.estimators", "auvsim.controllers", "auvsim.qp_backends")

_version = 0
_discovered = False
failures: list[str] = []  # one line per plug-in that failed to load in this process


def changed() -> None:
    """Record that a registry changed (called by the ``register`` functions)."""
    global _version
    _version += 1


@dataclass(frozen=True)
class Model:
    """A registered model of a block (a sea floor, an estimator): its name, its spec (the
    pydantic model of its block) and its factory."""

    name: str
    spec: type
    factory: Callable


def add(table: dict, entry) -> None:
    """Put ``entry`` in its registry ``table`` under ``entry.name`` (re-registering a name
    replaces it) and note the change."""
    table[entry.name] = entry
    changed()


def version() -> int:
    """How many registrations have happened in this process."""
    return _version


def discover() -> None:
    """Load the installed plug-ins of every group of :data:`GROUPS` (once per process)."""
    global _discovered
    if _discovered:
        return
    _discovered = True
    import inspect
    from importlib.metadata import entry_points

    for group in GROUPS:
        for ep in entry_points(group=group):
            try:
                obj = ep.load()
                if callable(obj) and not inspect.ismodule(obj):
                    obj()
            except Exception as exc:  # noqa: BLE001 - a broken plug-in must not stop auvsim
                dist = getattr(getattr(ep, "dist", None), "name", "?")
                line = (
                    f"auvsim: plug-in {ep.name!r} ({group}, {ep.value}, from {dist}) failed to load and is "
                    f"skipped: {type(exc).__name__}: {exc}"
                )
                failures.append(line)
                print(line, file=sys.stderr)
