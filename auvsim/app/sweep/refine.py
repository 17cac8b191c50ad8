"""The refinement of regions' boundaries over N axes: one strategy for ``--refine`` over the offset
alone (N = 1, the bisection of the region's edges) and over the offset and an initial-state axis
(N = 2, the quadtree of the maps).

Per configuration (the values of the sweep's axes that are not refined), a point (its values of
the refined axes, :mod:`.cells`) whose every repetition ran is labelled by its membership of the
regions followed (attraction, safe, smooth). The cells a boundary crosses are split along the axes
still above their resolution, and their children go the same way, until every crossed cell is at
the resolution. Which boundaries are followed is the strategy's scope: ``"all"`` every one (the
maps), ``"origin"`` those of the region around the smallest |offset| (the interval a
one-dimensional table reports, and what ``--refine`` over the offset has always sharpened). The
refinement has no memory: a round is a function of the points that ran, so ``--resume`` goes on
from the cases in the file.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from ...results.metrics import is_converged
from .cells import Point, PointIndex, component, descend, origin, rnd
from .spec import Case, SweepSpec, make_case
from .store import Row

REGIONS = ("attraction", "safe", "smooth")  # the regions a sweep finds, in this order
SCOPES = ("all", "origin")


def is_safe(row: Row) -> bool:
    """Converged without heading backward or violating a state bound."""
    s = row.summary or {}
    viol = s.get("state_bound_violation_max", math.nan)
    back = s.get("backward_duration_s", 0.0)
    return (
        is_converged(row.verdict)
        and not (back > 0)
        and (viol is None or (isinstance(viol, float) and math.isnan(viol)) or viol <= 0)
    )


def memberships(rows: list[Row]) -> dict[str, bool]:
    """A point's membership of each region: every one of its repetitions in it."""
    return {
        "attraction": all(is_converged(r.verdict) for r in rows),
        "safe": all(is_safe(r) for r in rows),
        "smooth": all(r.verdict == "converged" for r in rows),
    }


@dataclass(frozen=True)
class Strategy:
    """What a refinement refines: its axes (the offset first), their resolutions, the regions whose
    boundaries it follows and which of those boundaries (:data:`SCOPES`)."""

    axes: tuple[str, ...]
    resolution: tuple[float, ...]
    follow: tuple[str, ...] = ("attraction",)
    scope: str = "all"

    def __post_init__(self):
        if len(self.axes) != len(self.resolution) or not self.axes or self.scope not in SCOPES:
            raise ValueError(f"a refinement of {self.axes} at {self.resolution}, scope {self.scope!r}")

    def labels(self, members: dict[Point, dict[str, bool]]) -> dict[Point, tuple]:
        """Each point's label: its membership of the regions followed, in their order."""
        return {p: tuple(m[r] for r in self.follow) for p, m in members.items()}


def next_points(values: list[list[float]], labels: dict[Point, tuple], strategy: Strategy) -> list[Point]:
    """The points of the next round over the grid ``values`` (one list per refined axis), given the
    labels of the points that ran; [] when every boundary followed is resolved. Sorted."""
    pending, leaves = descend(values, labels, strategy.resolution)
    if strategy.scope == "all" or not pending:
        return sorted({p for miss in pending.values() for p in miss})
    index = PointIndex(labels)
    seed = origin(labels)
    need: set[Point] = set()
    for i in range(len(strategy.follow)):
        comp = component(leaves, index, lambda p, i=i: labels[p][i], seed)
        for cell, miss in pending.items():
            pts = index.points(cell)
            if len({labels[p][i] for p in pts}) > 1 and any(p in comp for p in pts):
                need |= miss
    return sorted(need)


# -- the strategy on a sweep: configurations and points ----------------------------------------
def other_axes(spec: SweepSpec, axes: tuple[str, ...]) -> list[str]:
    """The sweep's axes that are not refined: a configuration is a value of each."""
    return [k for k in spec.axes if k not in axes]


def configurations(spec: SweepSpec, axes: tuple[str, ...]) -> list[tuple]:
    """Every combination of the values of the axes other than ``axes``, in axis order."""
    other = [v for k, v in spec.axes.items() if k not in axes]
    return list(itertools.product(*other)) if other else [()]


def split(spec: SweepSpec, axes: tuple[str, ...], case: Case) -> tuple[tuple, Point]:
    """A case's configuration and its point (its values of ``axes`` the sweep has, rounded)."""
    cfg, pt = [], {}
    for k, v in zip(spec.axes, case.values):
        if k in axes:
            pt[k] = rnd(v)
        else:
            cfg.append(v)
    return tuple(cfg), tuple(pt[k] for k in axes if k in pt)


def case_values(spec: SweepSpec, axes: tuple[str, ...], config: tuple, point: Point) -> tuple:
    """The axis values of the case of configuration ``config`` at ``point``."""
    it = iter(config)
    return tuple(point[axes.index(k)] if k in axes else next(it) for k in spec.axes)


def points_by_config(spec: SweepSpec, axes: tuple[str, ...], rows: dict[str, Row]) -> dict[tuple, dict]:
    """The finished cases per configuration and point."""
    out: dict[tuple, dict[Point, list[Row]]] = {}
    for r in rows.values():
        cfg, p = split(spec, axes, r.case)
        out.setdefault(cfg, {}).setdefault(p, []).append(r)
    return out


def complete_members(spec: SweepSpec, pts: dict[Point, list[Row]]) -> dict[Point, dict[str, bool]]:
    """The memberships of the points whose every repetition ran."""
    return {p: memberships(rs) for p, rs in pts.items() if len({r.case.rep for r in rs}) >= spec.seeds}


def refinement_round(spec: SweepSpec, rows: dict[str, Row], strategy: Strategy) -> list[Case]:
    """The cases of the next round of every configuration (every repetition of each new point not
    run yet, configuration by configuration, points sorted); [] when every boundary is resolved."""
    axes = strategy.axes
    if any(k not in spec.axes for k in axes):
        return []
    values = [spec.axes[k] for k in axes]
    grouped = points_by_config(spec, axes, rows)
    new: list[Case] = []
    for config in configurations(spec, axes):
        labels = strategy.labels(complete_members(spec, grouped.get(config, {})))
        for p in next_points(values, labels, strategy) if labels else []:
            for rep in range(spec.seeds):
                c = make_case(spec, case_values(spec, axes, config, p), rep, refined=True)
                if c.key not in rows:
                    new.append(c)
    return new
