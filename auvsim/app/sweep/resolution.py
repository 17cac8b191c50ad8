"""What ``--refine`` refines to: the resolution per axis (``--resolution``), the regions whose
boundaries it follows (``--refine-regions``), the record of both in a sweep file, the cases of a
full grid at that resolution, and the bound on refined cases.

The offset alone (``R``) refines the region over the offset (N = 1); a second axis, an
initial-state key swept with ``--set`` (``KEY=R``), makes the region a map over two axes (N = 2).
:meth:`Resolution.strategy` is the refinement (:class:`.refine.Strategy`) it asks for.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from ...core.errors import ScenarioError
from .refine import REGIONS, Strategy
from .spec import MAX_CASES, OFFSET_KEY, SweepSpec

REFINE_TOL_M = 1.0  # the offset's resolution when --resolution does not give it (m)
PLANE_PREFIX = "initial."  # the second axis of a plane: an initial-state key
EPS = 1e-9  # coordinates are rounded to 9 decimals (as refined offsets are)
MIN_RESOLUTION = 1e-6  # finer than this, rounded coordinates would no longer differ
UNITS = (("_radps", "rad/s"), ("_mps", "m/s"), ("_rad", "rad"), ("_m", "m"), ("_s", "s"))


def unit_of(key: str) -> str:
    """The unit in a scenario key's name (``initial.pitch_rad`` -> ``rad``; "1" when none)."""
    return next((u for suffix, u in UNITS if key.endswith(suffix)), "1")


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

    @property
    def axes(self) -> tuple[str, ...]:
        """The refined axes: the offset, and the second axis of a plane."""
        return (OFFSET_KEY, self.key) if self.plane else (OFFSET_KEY,)

    def strategy(self) -> Strategy:
        """The refinement this resolution asks for: over the offset, the edges of the region around
        the smallest |offset| (the interval the region table reports); over a plane, every boundary
        (the map)."""
        res = (self.offset, self.step) if self.plane else (self.offset,)
        return Strategy(self.axes, res, tuple(self.follow), "all" if self.plane else "origin")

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
