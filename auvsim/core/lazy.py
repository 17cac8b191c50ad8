"""Names of a package that import their module on first use (PEP 562).

A package's ``__init__`` names what it offers; the modules behind some names are costly to import
(numba kernels, PIQP, a filter) and a command that never uses them should not pay for them. Such
a package sets ``__getattr__ = lazy_attributes(__name__, {name: module, ...})``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_attributes(package: str, names: dict[str, str]) -> Callable[[str], object]:
    """A module ``__getattr__`` for ``package``: each name of ``names`` is looked up in
    ``package.<its module>``, imported when the name is first asked for; any other name is an
    ``AttributeError``, as for a module without it."""

    def __getattr__(name: str):
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    return __getattr__
