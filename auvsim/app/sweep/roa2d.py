"""Regions over two initial-state axes: the offset and one more (initial pitch, surge, heave or
pitch rate), refined adaptively to a resolution per axis, and the resolution of ``--refine``.

The plane of a configuration (the values of the sweep's other axes) is sampled at points
(offset, second value); a point's label is whether every repetition there converged (the
region of attraction), converged safely and converged smoothly (:mod:`.roa`). The grid's
consecutive values make the first cells; a cell whose points do not all agree (the boundary
crosses it) is split, along each axis whose side is still above the resolution, at the
midpoints, and its children go the same way: a quadtree that follows the boundary and leaves
the cells inside and outside alone. A cell's points are every point in it or on its sides,
so a boundary that leaves a refined cell through the side of a coarse neighbour shows there
and refines that neighbour too. The refinement has no memory: the next round is a function of
the points that ran (:func:`plane_round`), so ``--resume`` goes on from the cases in the file.

The refined cells tile the plane (:func:`leaves`): the area of a region is the cells that lie
in it, plus, for the cells the boundary crosses, the share of their points in it; its bounds
are the cells wholly in it and those plus the crossed ones. The boundary is a set of segments
across the crossed cells (:func:`boundary_segments`), each within a cell of the boundary.
"""

from __future__ import annotations

import bisect
import itertools
import json
import math
from dataclasses import dataclass

from ...core.errors import ScenarioError
from ...results.metrics import is_converged
from .roa import REFINE_TOL_M, is_safe
from .spec import MAX_CASES, OFFSET_KEY, Case, SweepSpec, make_case
from .store import Row

REGIONS = ("attraction", "safe", "smooth")  # the regions a map holds, in this order
PLANE_PREFIX = "initial."  # the second axis of a plane: an initial-state key
EPS = 1e-9  # coordinates are rounded to 9 decimals (as refined offsets are)
MIN_RESOLUTION = 1e-6  # finer than this, rounded coordinates would no longer differ
UNITS = (("_radps", "rad/s"), ("_mps", "m/s"), ("_rad", "rad"), ("_m", "m"), ("_s", "s"))

Point = tuple[float, float]
Rect = tuple[float, float, float, float]  # x0, x1, y0, y1


def unit_of(key: str) -> str:
    """The unit in a scenario key's name (``initial.pitch_rad`` -> ``rad``; "1" when none)."""
    return next((u for suffix, u in UNITS if key.endswith(suffix)), "1")


def _r(v: float) -> float:
    return round(float(v), 9)


# -- the resolution ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Resolution:
    """What ``--refine`` refines to: the offset's resolution (m) and, for a two-dimensional
    region, the second axis (an initial-state key swept with ``--set``) and its resolution."""

    offset: float = REFINE_TOL_M
    key: str | None = None
    step: float | None = None
    follow: tuple[str, ...] = ("attraction",)  # the regions whose boundaries a plane's refinement follows

    @property
    def plane(self) -> bool:
        """Whether the region is two-dimensional (offset x :attr:`key`)."""
        return self.key is not None

    def as_dict(self) -> dict[str, float]:
        """Axis -> resolution."""
        return {OFFSET_KEY: self.offset, **({self.key: self.step} if self.plane else {})}

    def to_json(self) -> str:
        """The file attribute ``refine_resolution_json``: axis -> resolution, and the regions followed
        when they are not the region of attraction alone."""
        extra = {} if self.follow == ("attraction",) else {"follow": list(self.follow)}
        return json.dumps({"axes": self.as_dict(), **extra})

    @classmethod
    def from_json(cls, text) -> Resolution | None:
        """The resolution a sweep file records; ``None`` when it is damaged."""
        try:
            rec = json.loads(text)
            d = dict(rec["axes"])
            follow = tuple(rec.get("follow", ("attraction",)))
            res = float(d.pop(OFFSET_KEY))
            if (
                not (math.isfinite(res) and res > 0)
                or len(d) > 1
                or not follow
                or any(r not in REGIONS for r in follow)
            ):
                return None
            if not d:
                return cls(res, follow=follow)
            ((key, step),) = d.items()
            step = float(step)
            return cls(res, str(key), step, follow) if math.isfinite(step) and step > 0 else None
        except (TypeError, ValueError, KeyError, AttributeError):
            return None

    def text(self) -> str:
        """The resolution for a message: "0.5 m x 0.05 rad"."""
        return f"{self.offset:g} m" + (f" x {self.step:g} {unit_of(self.key)}" if self.plane else "")


def stored_resolution(text, spec: SweepSpec) -> Resolution | None:
    """The resolution a sweep file records (its attribute ``refine_resolution_json``, written by a
    refined sweep), checked against the sweep's axes; ``None`` when it records none. Raises
    ``ValueError`` naming what is wrong when it is damaged."""
    if text is None:
        return None
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    res = Resolution.from_json(text)
    if res is None:
        raise ValueError(f"attribute refine_resolution_json is not a resolution per axis ({str(text)[:80]!r})")
    if OFFSET_KEY not in spec.axes or not numeric_values(spec.axes[OFFSET_KEY]):
        raise ValueError("attribute refine_resolution_json refines an offset axis the sweep does not have")
    if res.plane and (
        res.key not in spec.axes
        or res.key == OFFSET_KEY
        or not numeric_values(spec.axes[res.key])
        or len(spec.axes[res.key]) < 2
    ):
        raise ValueError(f"attribute refine_resolution_json names {res.key[:80]!r}, not a numeric axis of the sweep")
    return res


def _number(token: str, where: str) -> float:
    try:
        v = float(token)
    except ValueError:
        raise ScenarioError([f"{where}: expected a number > 0, got {token!r}"]) from None
    if not math.isfinite(v) or v <= 0:
        raise ScenarioError([f"{where}: expected a number > 0, got {token!r}"])
    if v < MIN_RESOLUTION:
        raise ScenarioError([f"{where}: {v:g} is finer than auvsim resolves ({MIN_RESOLUTION:g})"])
    return v


def numeric_values(vals) -> bool:
    """Whether an axis' values are all plain numbers (not booleans)."""
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)


def parse_regions(text: str, where: str = "--refine-regions") -> tuple[str, ...]:
    """The regions whose boundaries the refinement follows: comma-separated names of
    :data:`REGIONS`, or "all"; in :data:`REGIONS`' order."""
    names = [t.strip() for t in str(text).split(",")]
    if names == ["all"]:
        return REGIONS
    bad = [n for n in names if n not in REGIONS]
    if bad or not names:
        raise ScenarioError([f"{where}: expected all or some of {', '.join(REGIONS)} (comma-separated), got {text!r}"])
    return tuple(r for r in REGIONS if r in names)


def initial_keys() -> list[str]:
    """The initial-state keys a plane's second axis may be (every ``initial.*`` key but the offset)."""
    from ...scenario import Initial

    return [PLANE_PREFIX + k for k in Initial.model_fields if PLANE_PREFIX + k != OFFSET_KEY]


def parse_resolution(
    items: list[str], spec: SweepSpec, where: str = "--resolution", follow: tuple[str, ...] = ("attraction",)
) -> Resolution:
    """``--resolution`` as given (repeatable; items may be comma-separated): ``R``, the offset's
    resolution in m, or ``KEY=R`` for an axis; a second axis (an initial-state key swept with
    ``--set``, two values or more) makes the region two-dimensional. ``follow``: the regions whose
    boundaries are refined. Every problem is listed."""
    problems: list[str] = []
    offset, second = None, None
    tokens = [t.strip() for item in items for t in str(item).split(",")]
    for t in tokens:
        key, sep, val = t.rpartition("=")
        key = key.strip() if sep else OFFSET_KEY
        w = f"{where} {t}"
        if not val.strip():
            problems.append(f"{w}: expected R (the offset's resolution, m) or KEY=R")
            continue
        try:
            r = _number(val.strip(), w)
        except ScenarioError as exc:
            problems.extend(exc.problems)
            continue
        if key == OFFSET_KEY:
            if offset is not None:
                problems.append(f"{w}: the offset's resolution is given twice")
            offset = r
            continue
        if not key.startswith(PLANE_PREFIX) or key not in initial_keys():
            problems.append(
                f"{w}: the second axis of a region must be an initial-state key "
                f"({', '.join(initial_keys())}), not {key}"
            )
        elif key not in spec.axes:
            problems.append(f"{w}: {key} is not an axis of the sweep; sweep it with --set {key}=V1,V2,...")
        elif not numeric_values(spec.axes[key]) or len(spec.axes[key]) < 2:
            problems.append(f"{w}: {key} needs two or more numbers as its values (--set {key}=V1,V2,...)")
        elif second is not None and second[0] != key:
            problems.append(f"{w}: a region has two axes: the offset and one more ({second[0]} is given already)")
        elif second is not None:
            problems.append(f"{w}: the resolution of {key} is given twice")
        else:
            second = (key, r)
    if OFFSET_KEY not in spec.axes:
        problems.append(f"{where}: the sweep has no offset axis to refine (--offsets START:STOP:STEP)")
    elif second is not None and len(spec.axes[OFFSET_KEY]) < 2:
        problems.append(f"{where}: a two-dimensional region needs two or more offsets")
    if problems:
        raise ScenarioError(problems)
    off = offset if offset is not None else REFINE_TOL_M
    return Resolution(off, *second, follow=follow) if second else Resolution(off, follow=follow)


def grid_equivalent(spec: SweepSpec, res: Resolution) -> int:
    """The cases of a full grid at the resolution ``res`` over the sweep's span: the offset axis
    (and the second axis of a plane) at that spacing, the other axes and the seeds as they are."""
    n = spec.seeds
    for k, vals in spec.axes.items():
        step = res.offset if k == OFFSET_KEY else (res.step if k == res.key else None)
        if step is None or not numeric_values(vals) or len(vals) < 2:
            n *= len(vals)
            continue
        span = max(vals) - min(vals)
        n *= max(len(vals), math.ceil(span / step - EPS) + 1)
    return n


# -- the algorithm on a plane of labelled points ------------------------------------------------
class _Index:
    """Labelled points by row (second-axis value), each row's offsets sorted: the points in a
    closed rectangle by bisection."""

    def __init__(self, labels: dict[Point, object]):
        self.labels = labels
        rows: dict[float, list[float]] = {}
        for x, y in labels:
            rows.setdefault(y, []).append(x)
        self.ys = sorted(rows)
        self.rows = {y: sorted(xs) for y, xs in rows.items()}

    def points(self, rect: Rect) -> list[Point]:
        x0, x1, y0, y1 = rect
        out = []
        for y in self.ys[bisect.bisect_left(self.ys, y0 - EPS) : bisect.bisect_right(self.ys, y1 + EPS)]:
            xs = self.rows[y]
            out.extend((x, y) for x in xs[bisect.bisect_left(xs, x0 - EPS) : bisect.bisect_right(xs, x1 + EPS)])
        return out

    def mixed(self, rect: Rect) -> bool:
        first = None
        for p in self.points(rect):
            lab = self.labels[p]
            if first is None:
                first = lab
            elif lab != first:
                return True
        return False


def _corners(rect: Rect) -> list[Point]:
    x0, x1, y0, y1 = rect
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def _children(rect: Rect, res: tuple[float, float]) -> list[Rect]:
    """The cell split at its midpoints along each axis whose side is above the resolution
    ([] when it is at the resolution on both)."""
    x0, x1, y0, y1 = rect
    xs = [x0, _r(0.5 * (x0 + x1)), x1] if x1 - x0 > res[0] + EPS else [x0, x1]
    ys = [y0, _r(0.5 * (y0 + y1)), y1] if y1 - y0 > res[1] + EPS else [y0, y1]
    if len(xs) == 2 and len(ys) == 2:
        return []
    return [(a, b, c, d) for a, b in zip(xs, xs[1:]) for c, d in zip(ys, ys[1:])]


def _descend(xs: list[float], ys: list[float], labels: dict[Point, object], res: tuple[float, float]):
    """The refinement as it stands: ``(need, leaves)``, the points the next round runs and the
    cells that tile the plane now. A cell is split when its points disagree and a side is above
    the resolution; a child is entered once its corners ran (else its corners are needed and the
    cell stays a leaf)."""
    xs, ys = sorted(_r(v) for v in xs), sorted(_r(v) for v in ys)
    index = _Index(labels)
    need: set[Point] = set()
    leaves: list[Rect] = []
    stack = [(a, b, c, d) for a, b in zip(xs, xs[1:]) for c, d in zip(ys, ys[1:])]
    while stack:
        rect = stack.pop()
        kids = _children(rect, res) if all(p in labels for p in _corners(rect)) and index.mixed(rect) else []
        missing = {p for k in kids for p in _corners(k) if p not in labels}
        if missing:
            need |= missing
        if missing or not kids:
            leaves.append(rect)
        else:
            stack.extend(kids)
    return need, leaves


def plane_round(xs, ys, labels: dict[Point, object], res: tuple[float, float]) -> list[Point]:
    """The points of the next refinement round of the plane whose grid is ``xs`` x ``ys``, given
    the labels of the points that ran (keys rounded to 9 decimals), to resolution ``res``
    (per axis); [] when the boundary is resolved. Sorted."""
    return sorted(_descend(xs, ys, labels, res)[0])


def leaves(xs, ys, labels: dict[Point, object], res: tuple[float, float]) -> list[Rect]:
    """The cells that tile the plane as the refinement left it (see :func:`plane_round`)."""
    return _descend(xs, ys, labels, res)[1]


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
        index = _Index(self.points)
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
    index = _Index(members)
    areas, boundary = {}, {}
    size = [0.0, 0.0]
    for r in REGIONS:
        est = lo = band = 0.0
        segs = []
        for rect in cells:
            pts = index.points(rect)
            inn = [members[p][r] for p in pts]
            a = (rect[1] - rect[0]) * (rect[3] - rect[2])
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
    other = [v for k, v in spec.axes.items() if k not in (OFFSET_KEY, key)]
    return list(itertools.product(*other)) if other else [()]


def plane_config_keys(spec: SweepSpec, key: str) -> list[str]:
    return [k for k in spec.axes if k not in (OFFSET_KEY, key)]


def _split(spec: SweepSpec, key: str, case: Case) -> tuple[tuple, Point]:
    """A case's configuration (its values of the other axes) and its point on the plane."""
    cfg, x, y = [], 0.0, 0.0
    for k, v in zip(spec.axes, case.values):
        if k == OFFSET_KEY:
            x = _r(v)
        elif k == key:
            y = _r(v)
        else:
            cfg.append(v)
    return tuple(cfg), (x, y)


def _values(spec: SweepSpec, key: str, config: tuple, p: Point) -> tuple:
    """The axis values of the case of configuration ``config`` at the plane's point ``p``."""
    it = iter(config)
    return tuple(p[0] if k == OFFSET_KEY else (p[1] if k == key else next(it)) for k in spec.axes)


def _memberships(rows: list[Row]) -> dict[str, bool]:
    return {
        "attraction": all(is_converged(r.verdict) for r in rows),
        "safe": all(is_safe(r) for r in rows),
        "smooth": all(r.verdict == "converged" for r in rows),
    }


def plane_points(spec: SweepSpec, key: str, rows: dict[str, Row]) -> dict[tuple, dict[Point, list[Row]]]:
    """The finished cases per configuration and point of the plane (offset, ``key``)."""
    out: dict[tuple, dict[Point, list[Row]]] = {}
    for r in rows.values():
        cfg, p = _split(spec, key, r.case)
        out.setdefault(cfg, {}).setdefault(p, []).append(r)
    return out


def _members(spec: SweepSpec, pts: dict[Point, list[Row]]) -> dict[Point, dict[str, bool]]:
    """The memberships of the points whose every repetition ran."""
    return {p: _memberships(rs) for p, rs in pts.items() if len({r.case.rep for r in rs}) >= spec.seeds}


def plane_refinement_round(spec: SweepSpec, rows: dict[str, Row], res: Resolution) -> list[Case]:
    """The cases of the next refinement round of every configuration's plane (every repetition
    of each new point not run yet); [] when every boundary of the regions ``res.follow`` is resolved."""
    key, follow = res.key, res.follow
    xs, ys = spec.axes[OFFSET_KEY], spec.axes[key]
    grouped = plane_points(spec, key, rows)
    new: list[Case] = []
    for config in plane_configurations(spec, key):
        pts = grouped.get(config, {})
        members = _members(spec, pts)
        labels = {p: tuple(m[r] for r in follow) for p, m in members.items()}
        for p in plane_round(xs, ys, labels, (res.offset, res.step)):
            for rep in range(spec.seeds):
                c = make_case(spec, _values(spec, key, config, p), rep, refined=True)
                if c.key not in rows:
                    new.append(c)
    return new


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
        members = _members(spec, pts)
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


def refined_cap_note(n_refined: int) -> str | None:
    """The note when the next round would take the refined cases to ``n_refined``, beyond
    :data:`MAX_CASES` (the refinement stops before it); else ``None``."""
    if n_refined <= MAX_CASES:
        return None
    return (
        f"the refinement stopped: its next round would make {n_refined} refined cases (at most {MAX_CASES}), "
        "so its boundary is coarser than the resolution asked for; a coarser --resolution or a smaller sweep "
        "resolves it"
    )
