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
    all checked before the table is read and before any text is parsed."""
    from ...results.runfile import ResultsError
    from ..sweep import MAX_CASES

    n = f["cases"].shape[0] if f["cases"].shape else 0
    if n > MAX_REPORT_CASES:
        raise ResultsError(f"{path}: too large to report: {n} cases in its table (at most {MAX_REPORT_CASES})")
    for name in ("sweep_spec", "scenario_yaml"):
        size = _text_bytes(f, name)
        if size > MAX_SPEC_BYTES:
            raise ResultsError(f"{path}: too large to report: attribute {name} of {size} bytes "
                               f"(at most {MAX_SPEC_BYTES})")
    try:
        meta = json.loads(f.attrs["sweep_spec"])
        axes = meta["axes"]
        seeds = meta["seeds"]
        lengths = {str(k): len(v) for k, v in axes.items()}
    except (KeyError, ValueError, TypeError, AttributeError):
        return  # load_sweep_state reports a damaged spec
    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= MAX_CASES:
        raise ResultsError(f"{path}: cannot report: {seeds!r} seeds per case in its spec (expected a whole "
                           f"number from 1 to {MAX_CASES})")
    total = math.prod(lengths.values()) * seeds
    if total > MAX_CASES:
        named = [f"{v} ({k[:60]})" for k, v in lengths.items()]
        sizes = " x ".join(named[:6]) + (f" x ... ({len(named)} axes)" if len(named) > 6 else "")
        raise ResultsError(f"{path}: too large to report: its axes describe {total} cases ({sizes} values, "
                           f"{seeds} seed(s)); auvsim sweep writes at most {MAX_CASES}")


def shown(items: list, what: str = "configurations") -> tuple[list, str]:
    """The first :data:`MAX_FIGURE_CONFIGS` of ``items`` and a caption note when some are left out."""
    if len(items) <= MAX_FIGURE_CONFIGS:
        return items, ""
    return items[:MAX_FIGURE_CONFIGS], (f" Only the first {MAX_FIGURE_CONFIGS} of {len(items)} {what} are drawn "
                                        "(the table lists them all).")
