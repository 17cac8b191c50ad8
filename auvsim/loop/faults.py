"""Faults injected into a run through explicit hooks: a corrupted reading, a broken plant state,
a broken covariance, an observer of each control step. The robustness tests and studies use
them; :func:`auvsim.loop.simulate.simulate` takes them as ``faults=`` or from :func:`injected`
(for runs started further up, by the command or a sweep in this process).

A hook moves the part it reaches to its Python methods, so that it sees every call: a
measurement or plant hook the work between steps (``Plant.step``, ``Sensors.measure``), a
covariance hook the estimator's step (its ``step_flags``); the control hook runs after either
form of the control step. The numbers are those of the compiled loop bit for bit when no hook
changes anything (``tests/test_fused.py``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Faults:
    """The hooks (each optional). ``measurement(j, y)``: reading ``j`` (0 before the loop, ``j``
    after period ``j - 1``) may be altered in place. ``plant(k, z)``: the plant state (9,) after
    period ``k``, in place. ``covariance(j, cov)``: the filter's covariance after time update
    ``j`` (that of step ``j + 1``), in place; returning True skips the covariance check of that
    step. ``control(k, controller)``: after control step ``k``, to observe or alter it."""

    measurement: Callable[[int, np.ndarray], None] | None = None
    plant: Callable[[int, np.ndarray], None] | None = None
    covariance: Callable[[int, np.ndarray], bool] | None = None
    control: Callable[[int, object], None] | None = None


_active: list[Faults] = []


@contextlib.contextmanager
def injected(faults: Faults):
    """Every run simulated in this process inside the block gets ``faults``."""
    _active.append(faults)
    try:
        yield faults
    finally:
        _active.remove(faults)


def active() -> Faults | None:
    """The faults of the innermost :func:`injected` block, or None."""
    return _active[-1] if _active else None
