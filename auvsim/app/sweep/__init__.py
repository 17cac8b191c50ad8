"""``auvsim sweep``: many closed loops of one scenario, to map regions of attraction.

A sweep is a base scenario plus axes: the initial offsets, any scenario keys by
dotted name (``--set``), and Monte Carlo repetitions (``--seeds``). The cases
are the Cartesian product; every case is validated before any runs. Cases run
in worker processes (or on a Dask cluster) with the same loop as ``auvsim run``
(:func:`auvsim.app.runner.simulate_scenario`); only the parent writes the HDF5 file,
as results arrive, with a journal for crash safety (see :mod:`.store`).

One module per job: :mod:`.spec` (the axes and the cases, parsed once), :mod:`.study` (the sweep
as one object: its spec, cases, refinement, regions; what the executor and the store get),
:mod:`.cells` (cells, boundaries and regions over N axes), :mod:`.refine` (the one refinement of
the regions' boundaries over N axes), :mod:`.resolution` (what ``--refine`` refines to),
:mod:`.roa` (the regions over the offset: the tables), :mod:`.roa2d` (the maps over two axes),
:mod:`.executors` (running cases), :mod:`.store` (the results file and its journal),
:mod:`.driver` (the whole sweep, and its state read back from a file). The public names are
re-exported here.
"""

from __future__ import annotations

from .driver import case_from_row, load_sweep_state, run_sweep
from .executors import FORKSERVER_PRELOAD, DaskExecutor, LocalExecutor, run_case
from .refine import Strategy
from .roa import (
    PAPER_OFFSETS_M,
    REFINE_TOL_M,
    config_of,
    configurations,
    in_intervals,
    intervals,
    is_safe,
    median,
    membership,
    offset_of,
    offset_verdicts,
    refinement_round,
    region,
    regions_record,
    roa_table_rows,
    rows_by_config,
    with_offset,
)
from .roa2d import (
    Plane,
    Resolution,
    grid_equivalent,
    maps_record,
    parse_resolution,
    plane_refinement_round,
    region_maps,
)
from .spec import (
    MAX_CASES,
    OFFSET_KEY,
    Case,
    SweepSpec,
    case_data,
    case_key,
    derive_seed,
    describe,
    expand,
    load_sweep,
    make_case,
    parse_offsets,
    parse_scalar,
    parse_set,
    set_dotted,
    validate_cases,
)
from .store import ROW_FIGURES, Row, SweepFile, SweepState, field_units, make_row, row_dtype
from .study import Study

__all__ = [
    "case_from_row",
    "load_sweep_state",
    "run_sweep",
    "FORKSERVER_PRELOAD",
    "DaskExecutor",
    "LocalExecutor",
    "run_case",
    "REFINE_TOL_M",
    "config_of",
    "configurations",
    "is_safe",
    "median",
    "offset_of",
    "offset_verdicts",
    "refinement_round",
    "region",
    "roa_table_rows",
    "rows_by_config",
    "with_offset",
    "PAPER_OFFSETS_M",
    "in_intervals",
    "intervals",
    "membership",
    "regions_record",
    "Plane",
    "Resolution",
    "grid_equivalent",
    "maps_record",
    "parse_resolution",
    "plane_refinement_round",
    "region_maps",
    "MAX_CASES",
    "OFFSET_KEY",
    "Case",
    "SweepSpec",
    "case_data",
    "case_key",
    "derive_seed",
    "describe",
    "expand",
    "load_sweep",
    "make_case",
    "parse_offsets",
    "parse_scalar",
    "parse_set",
    "set_dotted",
    "validate_cases",
    "ROW_FIGURES",
    "Row",
    "SweepFile",
    "SweepState",
    "field_units",
    "make_row",
    "row_dtype",
    "Strategy",
    "Study",
]
