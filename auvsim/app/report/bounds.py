"""The report's size bounds, checked before anything large is read or drawn.

A sweep file's sizes are checked from its metadata first (:func:`check_sweep`): the rows of
its ``cases`` table, the size of its stored spec, and the cases its axes describe (an
``auvsim sweep`` never writes more than :data:`auvsim.app.sweep.MAX_CASES`); beyond a bound the
file is refused with one line naming it and what is too large (exit 2). Within them, the
figures draw at most :data:`MAX_FIGURE_CONFIGS` configurations (the tables list them all),
a legend of at most :data:`MAX_LEGEND` entries, and the convergence-probability table at
most :data:`MAX_PROBABILITY_COLUMNS` offsets (the figure shows them all); the captions say
what was left out. The probe's bounds (objects, bytes of one dataset, case groups read)
are in :mod:`auvsim.results.probe`.
"""

from __future__ import annotations

import json
import math

MAX_REPORT_CASES = 400_000  # rows of a sweep's cases table: MAX_CASES of the grid and as many refined
MAX_SPEC_BYTES = 4 * 2**20  # the stored sweep spec (JSON text)
MAX_FIGURE_CONFIGS = 20  # configurations drawn in one sweep figure (10 colours: each twice)
MAX_LEGEND = 12  # legend entries of one figure
MAX_PROBABILITY_COLUMNS = 60  # offsets in the convergence-probability table


def _text_bytes(f, name: str) -> int:
    """The size of the text attribute ``name`` of ``f`` (0 when absent). A fixed-size attribute is
    measured where HDF5 stores it, before reading; a variable-length string (its size is not
    stored) is read, which needs no more memory than the file holds, and measured before
    anything parses it."""
    if name not in f.attrs:
        return 0
    aid = f.attrs.get_id(name)
    if aid.dtype.kind != "O":
        return int(aid.get_storage_size())
    v = f.attrs[name]
    return len(v.encode("utf-8", "replace") if isinstance(v, str) else v) if isinstance(v, (str, bytes)) else 0


def check_sweep(f, path: str) -> None:
    """Refuse (``ResultsError``, exit 2) the open sweep file ``f`` when its table has more rows
    than :data:`MAX_REPORT_CASES`, its stored spec or scenario text is larger than
    :data:`MAX_SPEC_BYTES`, or its axes describe more cases than an ``auvsim sweep`` writes;
    all checked before the table is read and before any text is parsed. A stored spec that an
    ``auvsim sweep`` cannot have written (attribute ``sweep_spec`` missing or not JSON, axes that
    hold lists, mappings or nothing, keys or seeds of the wrong type: :func:`auvsim.app.sweep.spec.stored_axes`;
    an axis its table lacks; ``n_grid_cases`` other than the cases its axes describe) is
    "damaged sweep file" naming the attribute: never a sweep of "0 of 0 grid cases"."""
    from ...results.runfile import ResultsError
    from ..sweep import MAX_CASES

    n = f["cases"].shape[0] if f["cases"].shape else 0
    if n > MAX_REPORT_CASES:
        raise ResultsError(f"{path}: too large to report: {n} cases in its table (at most {MAX_REPORT_CASES})")
    for name in ("sweep_spec", "scenario_yaml"):
        size = _text_bytes(f, name)
        if size > MAX_SPEC_BYTES:
            raise ResultsError(
                f"{path}: too large to report: attribute {name} of {size} bytes (at most {MAX_SPEC_BYTES})"
            )
    from ..sweep.spec import stored_axes

    def damaged(attr: str, why: str) -> ResultsError:
        return ResultsError(f"{path}: damaged sweep file: attribute {attr}: {why}")

    if "sweep_spec" not in f.attrs:
        raise damaged("sweep_spec", "missing")
    text = f.attrs["sweep_spec"]
    try:
        meta = json.loads(text.decode("utf-8") if isinstance(text, bytes) else text)
    except (ValueError, TypeError) as exc:  # TypeError: not text at all (a number, an array)
        raise damaged("sweep_spec", f"not JSON text ({exc})") from None
    try:
        axes, seeds = stored_axes(meta)
    except ValueError as exc:
        raise damaged("sweep_spec", str(exc)) from None
    lengths = {k: len(v) for k, v in axes.items()}
    columns = f["cases"].dtype.names or ()
    lacking = [k for k in axes if k not in columns]
    if lacking:
        raise damaged("sweep_spec", f"axis {lacking[0][:60]!r} is not a column of its cases table")
    total = math.prod(lengths.values()) * seeds
    if total > MAX_CASES:
        named = [f"{v} ({k[:60]})" for k, v in lengths.items()]
        sizes = " x ".join(named[:6]) + (f" x ... ({len(named)} axes)" if len(named) > 6 else "")
        raise ResultsError(
            f"{path}: too large to report: its axes describe {total} cases ({sizes} values, "
            f"{seeds} seed(s)); auvsim sweep writes at most {MAX_CASES}"
        )
    import numpy as np

    grid = f.attrs.get("n_grid_cases")
    grid = grid.item() if isinstance(grid, np.generic) else grid
    if isinstance(grid, bool) or not isinstance(grid, int):
        raise damaged(
            "n_grid_cases", f"{'missing' if grid is None else repr(grid)[:60]}, expected the number of the grid's cases"
        )
    if grid != total:  # what the driver writes: the grid is every combination of the axes, times the seeds
        raise damaged("n_grid_cases", f"{grid} grid cases, where the axes of sweep_spec describe {total}")


def shown(items: list, what: str = "configurations") -> tuple[list, str]:
    """The first :data:`MAX_FIGURE_CONFIGS` of ``items`` and a caption note when some are left out."""
    if len(items) <= MAX_FIGURE_CONFIGS:
        return items, ""
    return items[:MAX_FIGURE_CONFIGS], (
        f" Only the first {MAX_FIGURE_CONFIGS} of {len(items)} {what} are drawn (the table lists them all)."
    )
