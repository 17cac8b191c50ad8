"""State estimation (step 1 of algorithm 4.1): the EKF, its algebra, its set-up from a scenario,
and the per-step flag bits. Importing the package loads the flags only; the filter loads when used."""

from __future__ import annotations

import importlib

from .flags import ESTIMATOR_FLAGS, FLAG_GATED, FLAG_NOT_FINITE, FLAG_REJECTED, FLAG_REPAIRED

_LAZY = {"EKF": "ekf", "make_ekf": "setup"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["EKF", "make_ekf", "ESTIMATOR_FLAGS", "FLAG_GATED", "FLAG_NOT_FINITE", "FLAG_REJECTED", "FLAG_REPAIRED"]
