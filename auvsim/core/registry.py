"""A counter of registry changes: the scenario schema is rebuilt after a sea-floor model or a
controller is registered (:func:`auvsim.seafloor.register`, :func:`auvsim.mpc.register`)."""

from __future__ import annotations

_version = 0


def changed() -> None:
    """Record that a registry changed (called by the ``register`` functions)."""
    global _version
    _version += 1


def version() -> int:
    """How many registrations have happened in this process."""
    return _version
