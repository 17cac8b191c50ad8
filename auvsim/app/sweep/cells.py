"""Cells, boundaries and regions over N axes: the one notion that the refinement (:mod:`.refine`),
the region tables (:mod:`.roa`), the maps (:mod:`.roa2d`), ``--resume`` and the report share.

A **point** is a tuple of coordinates, one per refined axis (the offset first), rounded to 9
decimals (as refined offsets always were). A **cell** is a closed box, flat as
``(lo_0, hi_0, lo_1, hi_1, ...)`` (in two dimensions ``(x0, x1, y0, y1)``); the first cells lie
between consecutive grid values of every axis, and a cell is split at its midpoints along each
axis whose side is still above that axis' resolution. A cell's points are every point that ran in
it or on its sides. A **boundary** crosses a cell when its points' labels differ. A **region** is
the set of points whose label puts them in it; its components are its points connected through
the cells whose every point is in it (in one dimension: its intervals).
"""

from __future__ import annotations

import bisect
import itertools
import math

EPS = 1e-9  # coordinates are rounded to 9 decimals
Point = tuple[float, ...]
Cell = tuple[float, ...]  # lo_0, hi_0, lo_1, hi_1, ...


def rnd(v: float) -> float:
    """A coordinate as points hold it: rounded to 9 decimals."""
    return round(float(v), 9)


def dims(cell: Cell) -> int:
    """The number of axes of a cell."""
    return len(cell) // 2


def sides(cell: Cell) -> list[float]:
    """The cell's side along each axis."""
    return [cell[2 * i + 1] - cell[2 * i] for i in range(dims(cell))]


def volume(cell: Cell) -> float:
    """The cell's length, area or volume (the product of its sides)."""
    return math.prod(sides(cell))


def corners(cell: Cell) -> list[Point]:
    """The cell's 2^N corners."""
    return list(itertools.product(*[(cell[2 * i], cell[2 * i + 1]) for i in range(dims(cell))]))


def _box(pairs) -> Cell:
    return tuple(v for pair in pairs for v in pair)


def grid_cells(values: list[list[float]]) -> list[Cell]:
    """The first cells: between consecutive values of every axis (values rounded and sorted), the
    first axis outermost."""
    vals = [sorted(rnd(v) for v in axis) for axis in values]
    return [_box(pairs) for pairs in itertools.product(*[list(zip(v, v[1:])) for v in vals])]


def children(cell: Cell, res: tuple[float, ...]) -> list[Cell]:
    """The cell split at its midpoints along each axis whose side is above its resolution ([] when
    every side is at the resolution)."""
    cuts = []
    for i, r in enumerate(res):
        lo, hi = cell[2 * i], cell[2 * i + 1]
        cuts.append([lo, rnd(0.5 * (lo + hi)), hi] if hi - lo > r + EPS else [lo, hi])
    if all(len(c) == 2 for c in cuts):
        return []
    return [_box(pairs) for pairs in itertools.product(*[list(zip(c, c[1:])) for c in cuts])]


class PointIndex:
    """Points by their coordinates, the last axis outermost, each level sorted: the points in a
    closed cell by bisection (in the order of their coordinates, the last axis slowest)."""

    def __init__(self, points):
        pts = list(points)
        self.n = len(pts[0]) if pts else 0
        self.tree = self._build(pts, self.n - 1) if pts else None

    def _build(self, pts, axis):
        if axis == 0:
            return sorted(p[0] for p in pts)
        groups: dict[float, list] = {}
        for p in pts:
            groups.setdefault(p[axis], []).append(p)
        keys = sorted(groups)
        return keys, [self._build(groups[k], axis - 1) for k in keys]

    def points(self, cell: Cell) -> list[Point]:
        """The points in the closed cell (within :data:`EPS`)."""
        out: list[Point] = []
        if self.tree is not None:
            self._query(self.tree, cell, self.n - 1, (), out)
        return out

    def _query(self, node, cell, axis, suffix, out):
        lo, hi = cell[2 * axis] - EPS, cell[2 * axis + 1] + EPS
        if axis == 0:
            out.extend((x, *suffix) for x in node[bisect.bisect_left(node, lo) : bisect.bisect_right(node, hi)])
            return
        keys, subs = node
        rows = range(bisect.bisect_left(keys, lo), bisect.bisect_right(keys, hi))
        if axis == 1:  # the rows of the first axis at once (most cells are looked up in a plane)
            x0, x1 = cell[0] - EPS, cell[1] + EPS
            for i in rows:
                xs, y = subs[i], keys[i]
                a, b = bisect.bisect_left(xs, x0), bisect.bisect_right(xs, x1)
                if a < b:
                    out.extend([(x, y, *suffix) for x in xs[a:b]])
            return
        for i in rows:
            self._query(subs[i], cell, axis - 1, (keys[i], *suffix), out)


def crossed(index: PointIndex, labels: dict, cell: Cell) -> bool:
    """Whether a boundary crosses the cell: its points' labels are not all the same."""
    first = None
    for p in index.points(cell):
        lab = labels[p]
        if first is None:
            first = lab
        elif lab != first:
            return True
    return False


def descend(values: list[list[float]], labels: dict[Point, object], res: tuple[float, ...]):
    """The cells as the points that ran leave them: ``(pending, leaves)``. A cell is split when its
    corners ran, a boundary crosses it and a side is above the resolution; a child is entered once
    its corners ran, else the cell stays a leaf and ``pending[cell]`` holds the corners its split
    needs. ``leaves`` tile the grid's box; the labels are compared as they are (tuples compare
    region by region)."""
    index = PointIndex(labels)
    pending: dict[Cell, set[Point]] = {}
    leaves: list[Cell] = []
    stack = grid_cells(values)
    while stack:
        cell = stack.pop()
        ran = all(p in labels for p in corners(cell))
        kids = children(cell, res) if ran and crossed(index, labels, cell) else []
        missing = {p for k in kids for p in corners(k) if p not in labels}
        if missing:
            pending[cell] = missing
        if missing or not kids:
            leaves.append(cell)
        else:
            stack.extend(kids)
    return pending, leaves


def component(leaves: list[Cell], index: PointIndex, inside, seed: Point) -> set[Point]:
    """The points of a region connected to ``seed`` through the cells whose every point is in it
    (``inside(point)``); empty when ``seed`` is not in it."""
    if not inside(seed):
        return set()
    parent: dict[Point, Point] = {}

    def find(p):
        while parent.get(p, p) != p:
            p = parent[p]
        return p

    for cell in leaves:
        pts = index.points(cell)
        if len(pts) > 1 and all(inside(p) for p in pts):
            root = find(pts[0])
            for p in pts[1:]:
                other = find(p)
                if other != root:
                    parent[other] = root
    root = find(seed)
    return {p for p in index.points(_everything(index)) if inside(p) and find(p) == root}


def _everything(index: PointIndex) -> Cell:
    return tuple(v for _ in range(index.n) for v in (-math.inf, math.inf))


def origin(points) -> Point:
    """The point of smallest |offset| (the first coordinate), ties to the lowest coordinates: the
    seed of the region a one-dimensional table reports."""
    return min(points, key=lambda p: (abs(p[0]), p))


def intervals_of(points: dict[float, bool]) -> list[tuple[float, float]]:
    """A one-dimensional region as a set: every maximal run of consecutive offsets in it (``points``:
    offset -> in it), as ``(lo, hi)`` in increasing order ([] when none is): its components when the
    cells are the gaps between the offsets."""
    out: list[tuple[float, float]] = []
    run: list[float] = []
    for o in sorted(points):
        if points[o]:
            run.append(o)
        elif run:
            out.append((run[0], run[-1]))
            run = []
    if run:
        out.append((run[0], run[-1]))
    return out
