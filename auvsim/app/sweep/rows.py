"""The sweep's schema: what one finished case is, as the program holds it (:class:`Row`,
:class:`SweepState`) and as the sweep file's tables store it: the row of ``cases`` (its dtype
:func:`row_dtype`, the figures :data:`ROW_FIGURES`, :func:`make_row`), the record of
``cases_summary`` (:func:`summary_dtype`, :func:`fits`) and the unit of every field
(:func:`field_units`). Owns no file: :mod:`.sweepfile` writes these into the output,
:mod:`.journal` and :mod:`.caselog` keep them while the sweep runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .spec import OFFSET_KEY, Case, SweepSpec

ROW_FIGURES = (
    "settling_time_s",
    "iae_m_s",
    "closed_loop_cost",
    "max_abs_beta_rad",
    "tv_beta_rad",
    "min_altitude_m",
    "max_abs_theta_rad",
    "backward_duration_s",
    "state_bound_violation_max",
    "solve_time_median_ms",
    "step_time_median_ms",
    "step_time_p95_ms",
    "oscillation_rad",
    "nees_mean_transient",
    "nees_mean_cruise",
)


def row_dtype(spec: SweepSpec, axis_values: dict[str, list]) -> np.dtype:
    """The table's row: the case key, one field per axis, the repetition, and the summary figures."""
    fields = [("key", "S17")]
    for k, vals in axis_values.items():
        if all(isinstance(v, bool) for v in vals):
            fields.append((k, "?"))
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            fields.append((k, "f8"))
        else:
            fields.append((k, "S64"))
    fields += [("rep", "i4"), ("seed", "i8"), ("refined", "?"), ("verdict", "S24"), ("headed_backward", "?")]
    fields += [(f, "f8") for f in ROW_FIGURES]
    fields += [("qp_failures", "i8"), ("wall_time_s", "f8"), ("error", "S256")]
    return np.dtype(fields)


@dataclass
class Row:
    """One finished case: its verdict, its summary (``None`` for an error case), the error text."""

    case: Case
    verdict: str
    summary: dict | None
    error: str
    wall_time_s: float


@dataclass
class SweepState:
    """A sweep's spec and its finished cases, by case key."""

    spec: SweepSpec
    rows: dict[str, Row] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)  # what the user should know (a rebuilt output)


def _kind(v) -> str | None:
    """The numpy kind of a summary figure's field: ``b`` boolean, ``i`` whole number, ``f`` number,
    ``O`` text; ``None`` for anything else."""
    if isinstance(v, (bool, np.bool_)):
        return "b"
    if isinstance(v, (int, np.integer)):
        return "i"
    if isinstance(v, (float, np.floating)):
        return "f"
    return "O" if isinstance(v, str) else None


def summary_dtype(summary: dict) -> np.dtype | None:
    """The record of :data:`SUMMARY_TABLE` for summaries like ``summary``: the key, then a field per
    figure (numbers ``f8``, whole numbers ``i8``, booleans ``?``, text variable-length UTF-8);
    ``None`` if a figure is none of these."""
    import h5py

    field = {"b": "?", "i": "i8", "f": "f8", "O": h5py.string_dtype()}
    kinds = [_kind(v) for v in summary.values()]
    if None in kinds:
        return None
    return np.dtype([("key", "S17")] + [(k, field[c]) for k, c in zip(summary, kinds)])


def fits(dtype: np.dtype, summary: dict) -> bool:
    """Whether ``summary`` has exactly the figures of the table's ``dtype``, each of its kind."""
    names = dtype.names[1:]
    return tuple(summary) == names and all(_kind(summary[k]) == dtype[k].kind for k in names)


def field_units(dtype) -> dict:
    """The unit of every field of the row ``dtype`` ("1" where it has none)."""
    u = {
        "settling_time_s": "s",
        "iae_m_s": "m s",
        "closed_loop_cost": "1",
        "solve_time_median_ms": "ms",
        "step_time_median_ms": "ms",
        "step_time_p95_ms": "ms",
        "max_abs_beta_rad": "rad",
        "tv_beta_rad": "rad",
        "min_altitude_m": "m",
        "max_abs_theta_rad": "rad",
        "backward_duration_s": "s",
        "state_bound_violation_max": "rad or m",
        "wall_time_s": "s",
        OFFSET_KEY: "m",
    }
    return {n: u.get(n, "1") for n in dtype.names}


def make_row(dtype, spec: SweepSpec, case: Case, result: dict) -> np.ndarray:
    """The table row (an array of one ``dtype`` record) of a case and its result."""
    row = np.zeros(1, dtype=dtype)
    r = row[0]
    r["key"] = case.key.encode()
    for k, v in zip(spec.axes, case.values):
        r[k] = str(v).encode()[:64] if dtype[k].kind == "S" else v
    r["rep"], r["seed"], r["refined"] = case.rep, case.seed, case.refined
    s = result["summary"]
    r["error"] = result["error"].encode("utf-8", "replace")[:256]
    r["wall_time_s"] = result["wall_time_s"]
    if s is None:
        r["verdict"] = b"error"
        for f in ROW_FIGURES:
            r[f] = math.nan
        r["qp_failures"] = -1
    else:
        r["verdict"] = s["verdict"].encode()
        r["headed_backward"] = s["headed_backward"] == "yes"
        for f in ROW_FIGURES:
            r[f] = s[f]
        r["qp_failures"] = s["qp_failures"]
    return row
