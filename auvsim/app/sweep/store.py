"""The sweep's store, the names the rest of the sweep imports from one place: the schema of a
finished case (:mod:`.rows`), the sweep file (:mod:`.sweepfile`) and its journal (:mod:`.journal`,
its log of summary-only cases :mod:`.caselog`). It owns nothing of its own."""

from __future__ import annotations

from ...results.readers import SUMMARY_TABLE
from .journal import check_journal, is_marker
from .rows import ROW_FIGURES, Row, SweepState, field_units, make_row, row_dtype, summary_dtype
from .sweepfile import SweepFile

__all__ = [
    "ROW_FIGURES",
    "SUMMARY_TABLE",
    "Row",
    "SweepFile",
    "SweepState",
    "check_journal",
    "field_units",
    "is_marker",
    "make_row",
    "row_dtype",
    "summary_dtype",
]
