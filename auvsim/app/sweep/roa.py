"""The regions over the offset, per configuration of the other axes (the region tables, the sweep
file's ``regions_json``): the converged initial offsets as a set of intervals (the components of
:mod:`.cells` in one dimension), the one around the smallest |offset|, whose edges ``--refine``
sharpens (:mod:`.refine`, N = 1), the safe and the smooth regions likewise, the paper's offsets,
and the estimator's Monte Carlo consistency."""

from __future__ import annotations

import math

import numpy as np

from ...results.metrics import is_converged
from . import refine
from .cells import intervals_of, origin
from .refine import Strategy
from .refine import is_safe as is_safe
from .refine import refinement_round as _refinement_round
from .resolution import REFINE_TOL_M
from .spec import OFFSET_KEY, Case, SweepSpec
from .store import Row, SweepState


def configurations(spec: SweepSpec) -> list[tuple]:
    """Every combination of the values of the axes other than the offset, in axis order."""
    return refine.configurations(spec, (OFFSET_KEY,))


def config_of(spec: SweepSpec, case: Case) -> tuple:
    """The configuration of ``case``: its values of the axes other than the offset."""
    return refine.split(spec, (OFFSET_KEY,), case)[0]


def offset_of(spec: SweepSpec, case: Case) -> float:
    """The initial offset of ``case`` (metres); the sweep must have the offset axis."""
    return float(case.values[list(spec.axes).index(OFFSET_KEY)])


def with_offset(spec: SweepSpec, config: tuple, offset: float) -> tuple:
    """The axis values of the case of configuration ``config`` at initial offset ``offset``."""
    vals, it = [], iter(config)
    for k in spec.axes:
        vals.append(float(offset) if k == OFFSET_KEY else next(it))
    return tuple(vals)


def offset_verdicts(spec: SweepSpec, rows: dict[str, Row], config: tuple, label=None) -> dict[float, list[str]]:
    """Per offset of one configuration, the verdicts (or ``label(row)``) of its repetitions."""
    out: dict[float, list[str]] = {}
    i_off = list(spec.axes).index(OFFSET_KEY)
    for row in rows.values():
        if config_of(spec, row.case) == config:
            out.setdefault(float(row.case.values[i_off]), []).append(row.verdict if label is None else label(row))
    return dict(sorted(out.items()))


def _by_offset(rows: list[Row], i_off: int, label) -> dict[float, list[str]]:
    """:func:`offset_verdicts` of rows of one configuration already (no configuration test)."""
    out: dict[float, list[str]] = {}
    for row in rows:
        out.setdefault(float(row.case.values[i_off]), []).append(label(row))
    return dict(sorted(out.items()))


def region(verdicts: dict[float, list[str]], ok=is_converged):
    """The largest contiguous run of offsets whose every repetition is ``ok`` and that
    contains the smallest |offset|; with the first failing offsets beyond it.
    Returns ``(lo, hi, fail_below, fail_above)`` or ``None`` when the smallest |offset| fails."""
    offs = sorted(verdicts)
    if not offs:
        return None
    good = [all(ok(v) for v in verdicts[o]) for o in offs]
    i0 = offs.index(origin([(o,) for o in offs])[0])  # the seed of the refinement's "origin" scope
    if not good[i0]:
        return None
    lo = hi = i0
    while lo > 0 and good[lo - 1]:
        lo -= 1
    while hi < len(offs) - 1 and good[hi + 1]:
        hi += 1
    return offs[lo], offs[hi], (offs[lo - 1] if lo > 0 else None), (offs[hi + 1] if hi < len(offs) - 1 else None)


def intervals(verdicts: dict[float, list[str]], ok=is_converged) -> list[tuple[float, float]]:
    """The region as a set: every maximal run of consecutive offsets whose every repetition is
    ``ok``, as ``(lo, hi)`` in increasing order ([] when none is)."""
    return intervals_of({o: all(ok(v) for v in vs) for o, vs in verdicts.items()})


def in_intervals(offset: float, ivs: list[tuple[float, float]]) -> bool:
    """Whether ``offset`` lies in one of the intervals ``ivs``."""
    return any(lo <= offset <= hi for lo, hi in ivs)


PAPER_OFFSETS_M = (20.0, 50.0, 100.0)  # the seed paper's initial offsets (figs. 2-7)


def membership(offset: float, verdicts: dict[float, list[str]]) -> str:
    """How an offset fares in a configuration: "smooth" (every repetition converged without
    oscillating), "converged" (every one converged, some oscillating), "fails", or "-" (not run)."""
    vs = verdicts.get(float(offset))
    if not vs:
        return "-"
    if all(v == "converged" for v in vs):
        return "smooth"
    return "converged" if all(is_converged(v) for v in vs) else "fails"


def region_labels(rows: list[Row], i_off: int, name: str) -> dict[float, list[str]]:
    """Per offset of rows of one configuration, a label per repetition that :func:`region` reads for
    the region ``name``: "attraction" (the verdicts), "safe" or "smooth" ("converged" where the
    case is in it)."""
    if name == "safe":
        return _by_offset(rows, i_off, lambda r: "converged" if is_safe(r) else "unsafe")
    if name == "smooth":
        return _by_offset(rows, i_off, lambda r: "converged" if r.verdict == "converged" else "not smooth")
    return _by_offset(rows, i_off, lambda r: r.verdict)


def refinement_round(
    spec: SweepSpec, rows: dict[str, Row], tol: float = REFINE_TOL_M, regions: tuple[str, ...] = ("attraction",)
) -> list[Case]:
    """Cases for the next bisection step of every open boundary bracket (wider than ``tol``) of the
    interval around the smallest |offset| of each region in ``regions`` ("attraction", "safe",
    "smooth"): the refinement over the offset alone (:func:`.refine.refinement_round`, N = 1)."""
    return _refinement_round(spec, rows, Strategy((OFFSET_KEY,), (tol,), tuple(regions), "origin"))


def rows_by_config(state: SweepState) -> dict[tuple, dict[str, Row]]:
    """The finished cases grouped by configuration in one pass, by case key; configurations
    without a case are absent."""
    spec = state.spec
    out: dict[tuple, dict[str, Row]] = {}
    for k, r in state.rows.items():
        out.setdefault(config_of(spec, r.case), {})[k] = r
    return out


def roa_table_rows(state: SweepState) -> list[dict]:
    """One entry per configuration: region of attraction and medians."""
    spec = state.spec
    out = []
    has_off = OFFSET_KEY in spec.axes
    grouped = rows_by_config(state)
    for config in configurations(spec):
        by_key = grouped.get(config)
        if not by_key:
            continue
        rows = list(by_key.values())
        conv = [r for r in rows if is_converged(r.verdict)]
        entry = {
            "config": dict(zip([k for k in spec.axes if k != OFFSET_KEY], config)),
            "cases": len(rows),
            "converged_share": len(conv) / len(rows),
            "median_settling_time_s": median([r.summary["settling_time_s"] for r in conv if r.summary]),
            "median_tv_beta_rad": median([r.summary["tv_beta_rad"] for r in conv if r.summary]),
            "errors": sum(r.verdict == "error" for r in rows),
        }
        if has_off:
            i_off = list(spec.axes).index(OFFSET_KEY)
            grid = _by_offset([r for r in rows if not r.case.refined], i_off, lambda r: r.verdict)
            allv = _by_offset(rows, i_off, lambda r: r.verdict)
            entry["roa_grid"] = region(grid)
            entry["grid_regions"] = intervals(grid)  # the region of attraction on the grid, every interval
            entry["roa_refined"] = region(allv)
            safe_v = _by_offset(rows, i_off, lambda r: "converged" if is_safe(r) else "unsafe")
            entry["roa_safe"] = region(safe_v)
            entry["roa_smooth"] = region(allv, ok=lambda v: v == "converged")
            # the regions as sets of intervals (all cases, refined ones included)
            entry["regions"] = {
                "attraction": intervals(allv),
                "safe": intervals(safe_v),
                "smooth": intervals(allv, ok=lambda v: v == "converged"),
            }
            entry["paper_offsets"] = {o: membership(o, allv) for o in PAPER_OFFSETS_M}
            entry["probability"] = {o: sum(is_converged(v) for v in vs) / len(vs) for o, vs in allv.items()}
        out.append(entry)
    return out


def regions_record(state: SweepState) -> list[dict]:
    """The regions of every configuration for the sweep file and the API (``regions_json``): its
    axis values, the regions of attraction, safe and smooth as lists of ``[lo, hi]`` intervals (m),
    and the paper's offsets' membership."""
    out = []
    for r in roa_table_rows(state):
        if "regions" in r:
            out.append(
                {
                    "config": r["config"],
                    **{k: [list(iv) for iv in v] for k, v in r["regions"].items()},
                    "paper_offsets": {f"{o:g}": m for o, m in r["paper_offsets"].items()},
                }
            )
    return out


def median(vals) -> float:
    """The median of the values that are numbers (not None, not NaN); NaN when there are none."""
    vals = [v for v in vals if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return float(np.median(vals)) if vals else math.nan


def consistency_rows(state: SweepState) -> list[dict]:
    """Monte Carlo consistency of the estimator per configuration (sweeps with ``--seeds`` > 1):
    the mean over the configuration's runs of each run's mean NEES in the transient and in
    cruise, against the 95 % band of an average of ``seeds`` NEES of n states (the vehicle model's
    state count: six for the paper's vehicle), chi2(n N) / N."""
    from ...core.chi2 import chi2_ppf

    spec = state.spec
    if spec.seeds < 2:
        return []
    out = []
    for config in configurations(spec):
        rows = [r for r in state.rows.values() if config_of(spec, r.case) == config and r.summary]
        if rows:
            n = state_count(spec, rows[0].case)
            lo, hi = chi2_ppf([0.025, 0.975], n * spec.seeds) / spec.seeds
            out.append(
                {
                    "config": dict(zip([k for k in spec.axes if k != OFFSET_KEY], config)),
                    "runs": len(rows),
                    "transient": _mean([r.summary.get("nees_mean_transient") for r in rows]),
                    "cruise": _mean([r.summary.get("nees_mean_cruise") for r in rows]),
                    "band": (lo, hi),
                }
            )
    return out


def state_count(spec: SweepSpec, case: Case) -> int:
    """The number of states of the case's vehicle model (6 when it cannot be told): the paper's six,
    the floor angle where the model's equations read the pitch, the model's further states."""
    try:
        from ...scenario import scenario_from_dict
        from ...vehicle import VEHICLES
        from ...vehicle.composed import Layout, reads_absolute_pitch
        from .spec import case_data

        ref = scenario_from_dict(case_data(spec, case), spec.source).vehicle_ref
        model = VEHICLES[ref.model]
        if model.rates is None:
            return 6
        p = model.scale(model.load(ref.file, spec.base_dir)[0], ref.length_scale)
        floor_angle = model.floor_angle if model.floor_angle is not None else reads_absolute_pitch(model, p)
        return Layout(model, floor_angle).nx
    except Exception:  # noqa: BLE001 - the band of a table only: never in the way of the sweep's results
        return 6


def _mean(vals) -> float:
    v = [x for x in vals if isinstance(x, (int, float)) and math.isfinite(x)]
    return float(np.mean(v)) if v else math.nan
