"""Maps of regions over two axes: the offset and an initial-state axis (initial pitch, surge, heave
or pitch rate), as the refinement (:mod:`.refine`, N = 2) leaves them, per configuration (the
values of the sweep's other axes).

A point is labelled by whether every repetition there converged (the region of attraction),
converged safely and converged smoothly. The cells (:mod:`.cells`) tile the plane: the area of a
region is the cells that lie in it, plus, for the cells the boundary crosses, the share of their
points in it; its bounds are the cells wholly in it and those plus the crossed ones. The boundary
is drawn as segments across the crossed cells (:func:`boundary_segments`), each within a cell.
The resolution and ``--refine-regions`` are :mod:`.resolution`'s (re-exported here).
"""

from __future__ import annotations

from dataclasses import dataclass

from .cells import PointIndex, descend, volume
from .refine import (
    REGIONS,
    Strategy,
    complete_members,
    configurations,
    memberships,
    next_points,
    other_axes,
    points_by_config,
)
from .refine import refinement_round as _refinement_round
from .resolution import (  # re-exported: the maps' resolution, where readers have always found it
    MIN_RESOLUTION as MIN_RESOLUTION,
)
from .resolution import PLANE_PREFIX as PLANE_PREFIX
from .resolution import Resolution, grid_equivalent, unit_of
from .resolution import initial_keys as initial_keys
from .resolution import numeric_values as numeric_values
from .resolution import parse_regions as parse_regions
from .resolution import parse_resolution as parse_resolution
from .resolution import refined_cap_note as refined_cap_note
from .resolution import stored_resolution as stored_resolution
from .spec import OFFSET_KEY, Case, SweepSpec
from .store import Row

Point = tuple[float, float]
Rect = tuple[float, float, float, float]  # x0, x1, y0, y1: a cell of the plane (:mod:`.cells`)
EPS = 1e-9
_Index = PointIndex  # the names benchmarks/roa.py reads the maps' points with
_memberships = memberships


# -- the algorithm on a plane of labelled points ------------------------------------------------
def plane_round(xs, ys, labels: dict[Point, object], res: tuple[float, float]) -> list[Point]:
    """The points of the next refinement round of the plane whose grid is ``xs`` x ``ys``, given
    the labels of the points that ran (keys rounded to 9 decimals), to resolution ``res``
    (per axis); [] when the boundary is resolved. Sorted. (:func:`.refine.next_points`, N = 2.)"""
    return next_points([xs, ys], labels, Strategy((OFFSET_KEY, "y"), tuple(res)))


def leaves(xs, ys, labels: dict[Point, object], res: tuple[float, float]) -> list[Rect]:
    """The cells that tile the plane as the refinement left it (see :func:`plane_round`)."""
    return descend([xs, ys], labels, tuple(res))[1]


def _perimeter(rect: Rect, pts: list[Point]) -> list[Point]:
    """The points on the sides of a cell, counter-clockwise from its lower-left corner."""
    x0, x1, y0, y1 = rect

    def on(a, b):
        return abs(a - b) <= EPS

    bottom = sorted((p for p in pts if on(p[1], y0)), key=lambda p: p[0])
    right = sorted((p for p in pts if on(p[0], x1) and not on(p[1], y0)), key=lambda p: p[1])
    top = sorted((p for p in pts if on(p[1], y1) and not on(p[0], x1)), key=lambda p: -p[0])
    left = sorted((p for p in pts if on(p[0], x0) and not on(p[1], y0) and not on(p[1], y1)), key=lambda p: -p[1])
    return bottom + right + top + left


def boundary_segments(rect: Rect, pts: list[Point], inside) -> list[tuple[Point, Point]]:
    """Where a region's boundary crosses a cell: going round its sides, each change of
    ``inside(point)`` between neighbouring points is a crossing at their midpoint; each run of
    points inside, from its entry to its exit, is one segment."""
    ring = _perimeter(rect, pts)
    if len(ring) < 2:
        return []
    inn = [bool(inside(p)) for p in ring]
    n = len(ring)
    cross = [
        (i, (0.5 * (ring[i][0] + ring[(i + 1) % n][0]), 0.5 * (ring[i][1] + ring[(i + 1) % n][1])))
        for i in range(n)
        if inn[i] != inn[(i + 1) % n]
    ]
    if not cross:
        return []
    start = next(j for j, (i, _) in enumerate(cross) if not inn[i])  # an entry into the region
    order = cross[start:] + cross[:start]
    return [(order[j][1], order[j + 1][1]) for j in range(0, len(order) - 1, 2)]


@dataclass
class Plane:
    """One configuration's map: its cells, their points' memberships, areas and boundaries."""

    config: dict
    axes: tuple[str, str]
    resolution: tuple[float, float]
    cases: int  # the cases of this configuration that ran
    grid_cases: int  # a full grid at the resolution, for this configuration
    cells: list[Rect]
    points: dict[Point, dict[str, bool]]  # point -> region -> member (points whose every repetition ran)
    areas: dict[str, tuple[float, float, float]]  # region -> (estimate, lower bound, upper bound)
    boundary: dict[str, list[tuple[Point, Point]]]  # region -> segments
    cell_size: tuple[float, float]  # the largest side of a cell a refined boundary crosses, per axis (0: none)
    follow: tuple[str, ...] = ("attraction",)  # the regions whose boundaries were refined

    def point_class(self, p: Point) -> str:
        """failed, converged (neither safe nor smooth), safe, smooth, or safe and smooth."""
        m = self.points[p]
        if not m["attraction"]:
            return "failed"
        return {(True, True): "safe and smooth", (True, False): "safe", (False, True): "smooth"}.get(
            (m["safe"], m["smooth"]), "converged"
        )

    def cell_classes(self) -> list[str]:
        """Per cell, the class all its points share (:meth:`point_class`), "boundary" where they
        differ (a boundary crosses it), "unknown" where none ran."""
        index = PointIndex(self.points)
        out = []
        for rect in self.cells:
            classes = {self.point_class(p) for p in index.points(rect)}
            out.append(classes.pop() if len(classes) == 1 else ("boundary" if classes else "unknown"))
        return out

    def record(self) -> dict:
        """The map as JSON-able data (the file attribute ``region_maps_json``)."""
        return {
            "config": self.config,
            "axes": list(self.axes),
            "units": [unit_of(a) for a in self.axes],
            "area_units": " ".join(unit_of(a) for a in self.axes),
            "resolution": list(self.resolution),
            "cell": list(self.cell_size),
            "follow": list(self.follow),
            "cases": self.cases,
            "grid_cases": self.grid_cases,
            "regions": {
                r: {
                    "area": self.areas[r][0],
                    "area_min": self.areas[r][1],
                    "area_max": self.areas[r][2],
                    "boundary": [[a[0], a[1], b[0], b[1]] for a, b in self.boundary[r]],
                }
                for r in REGIONS
            },
        }


def map_plane(xs, ys, members: dict[Point, dict[str, bool]], res: tuple[float, float], follow=("attraction",)):
    """The cells, areas, boundaries and resolved cell size of a plane whose points have the
    region memberships ``members``, refined following the regions ``follow``."""
    labels = {p: tuple(m[r] for r in follow) for p, m in members.items()}
    cells = leaves(xs, ys, labels, res)
    index = PointIndex(members)
    areas, boundary = {}, {}
    size = [0.0, 0.0]
    for r in REGIONS:
        est = lo = band = 0.0
        segs = []
        for rect in cells:
            pts = index.points(rect)
            inn = [members[p][r] for p in pts]
            a = volume(rect)
            if not inn:  # no case of it finished (a partial sweep): unknown, only in the upper bound
                band += a
            elif all(inn):
                est += a
                lo += a
            elif any(inn):
                est += a * sum(inn) / len(inn)
                band += a
                segs += boundary_segments(rect, pts, lambda p, r=r: members[p][r])
                if r in follow:
                    size = [max(size[0], rect[1] - rect[0]), max(size[1], rect[3] - rect[2])]
        areas[r] = (est, lo, lo + band)
        boundary[r] = segs
    return cells, areas, boundary, (size[0], size[1])


# -- the plane of a sweep ---------------------------------------------------------------------
def plane_configurations(spec: SweepSpec, key: str) -> list[tuple]:
    """Every combination of the values of the axes other than the offset and ``key``."""
    return configurations(spec, (OFFSET_KEY, key))


def plane_config_keys(spec: SweepSpec, key: str) -> list[str]:
    """The axes other than the offset and ``key``: a map's configuration is a value of each."""
    return other_axes(spec, (OFFSET_KEY, key))


def plane_points(spec: SweepSpec, key: str, rows: dict[str, Row]) -> dict[tuple, dict[Point, list[Row]]]:
    """The finished cases per configuration and point of the plane (offset, ``key``)."""
    return points_by_config(spec, (OFFSET_KEY, key), rows)


def plane_refinement_round(spec: SweepSpec, rows: dict[str, Row], res: Resolution) -> list[Case]:
    """The cases of the next refinement round of every configuration's plane (every repetition
    of each new point not run yet); [] when every boundary of the regions ``res.follow`` is resolved."""
    return _refinement_round(spec, rows, res.strategy())


def region_maps(spec: SweepSpec, rows: dict[str, Row], res: Resolution) -> list[Plane]:
    """The map of every configuration that has cases (see :class:`Plane`)."""
    key, follow = res.key, res.follow
    xs, ys = spec.axes[OFFSET_KEY], spec.axes[key]
    keys = plane_config_keys(spec, key)
    per_config = grid_equivalent(spec, res) // max(1, len(plane_configurations(spec, key)))
    grouped = plane_points(spec, key, rows)
    out = []
    for config in plane_configurations(spec, key):
        pts = grouped.get(config)
        if not pts:
            continue
        members = complete_members(spec, pts)
        cells, areas, boundary, size = map_plane(xs, ys, members, (res.offset, res.step), follow)
        out.append(
            Plane(
                dict(zip(keys, config)),
                (OFFSET_KEY, key),
                (res.offset, res.step),
                sum(len(v) for v in pts.values()),
                per_config,
                cells,
                members,
                areas,
                boundary,
                size,
                tuple(follow),
            )
        )
    return out


def maps_record(maps: list[Plane]) -> list[dict]:
    """Every configuration's map as JSON-able data."""
    return [m.record() for m in maps]
