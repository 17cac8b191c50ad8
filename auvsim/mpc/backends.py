"""The registry of QP backends, chosen by ``controller.qp_solver`` of the linear MPCs.

A backend is one module with a class on the arrays of :class:`auvsim.mpc.qp.QPArrays` (built as
``cls(nz, m, max_iter, eps_abs, eps_rel)``; ``solve(update_H, update_G, update_bounds) ->
status`` of :class:`auvsim.mpc.base.Status`, the solution in ``solution``, ``iterations`` and
``solve_time_s`` set); one :func:`register` line makes it a choice of the scenario schema. The
class loads when first asked for (a backend's solver may be optional).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class QPBackend:
    """A registered QP backend: how to load its class, and whether it can run here."""

    name: str
    load: Callable  # () -> the backend class
    available: Callable = lambda: None  # () -> None, or why it cannot run here


QP_BACKENDS: dict[str, QPBackend] = {}


def register(name: str, load: Callable, available: Callable | None = None) -> None:
    """Make a QP backend a choice of ``controller.qp_solver`` (re-registering replaces).
    ``load()`` returns the backend class; ``available()`` None, or why it cannot run here."""
    from ..core import registry

    registry.add(QP_BACKENDS, QPBackend(name, load, available or (lambda: None)))


def qp_backend(name: str):
    """The QP backend class of ``controller.qp_solver``."""
    return QP_BACKENDS[name].load()


def qp_available(name: str) -> str | None:
    """None if the backend can run here, else why not."""
    return QP_BACKENDS[name].available()


def _lazy(module: str, name: str) -> Callable:
    def load():
        return getattr(importlib.import_module(f"{__package__}.{module}"), name)

    return load


def _daqp_available() -> str | None:
    from .daqp_backend import daqp_version

    return None if daqp_version() else "qp_solver 'daqp' needs DAQP, which is not installed; pip install 'auvsim[daqp]'"


register("piqp", _lazy("piqp_backend", "DenseQP"))
register("daqp", _lazy("daqp_backend", "DaqpQP"), _daqp_available)
