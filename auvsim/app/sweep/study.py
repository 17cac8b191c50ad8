"""A sweep as one object: its spec (the base scenario and its axes: the offset and any ``--set`` or
initial-state key, parsed once by :mod:`.spec`), its cases (the grid, then the refinement's
rounds), its refinement (:class:`.refine.Strategy` over the refined axes, from the
:class:`.resolution.Resolution`) and its regions and maps. The driver (:mod:`.driver`) runs a
study: the executor gets each case's payload from it, the store its spec and attributes, the
tables and the report its regions; a sweep file read back (``--resume``, ``auvsim report``) is a
study again (:func:`spec_from_file`), with the same notions of a cell, a boundary and a region.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from .refine import Strategy, refinement_round
from .resolution import Resolution, grid_equivalent
from .spec import Case, SweepSpec, case_data, expand, make_case
from .store import Row, SweepState


@dataclass
class Study:
    """A sweep: its spec, whether it refines, and to what (:attr:`resolution`)."""

    spec: SweepSpec
    resolution: Resolution = field(default_factory=Resolution)
    refine: bool = False

    def __post_init__(self):
        if self.resolution is None:
            self.resolution = Resolution()

    @property
    def strategy(self) -> Strategy:
        """The refinement over the refined axes (the offset, and the second axis of a map)."""
        return self.resolution.strategy()

    def first(self) -> Case:
        """The case of the first value of every axis (checked before the grid is made)."""
        return make_case(self.spec, tuple(v[0] for v in self.spec.axes.values()), 0)

    def grid(self) -> list[Case]:
        """The grid: the Cartesian product of the axes times the repetitions."""
        return expand(self.spec)

    def next_round(self, rows: dict[str, Row]) -> list[Case]:
        """The cases of the refinement's next round from the cases that ran ([] when it does not
        refine, or every boundary it follows is resolved)."""
        return refinement_round(self.spec, rows, self.strategy) if self.refine else []

    def payload(self, case: Case, summary_only: bool) -> dict:
        """What an executor runs for ``case`` (:func:`.executors.run_case`'s argument)."""
        return {
            "key": case.key,
            "data": case_data(self.spec, case),
            "source": self.spec.source,
            "base_dir": str(self.spec.base_dir),
            "summary_only": summary_only,
        }

    def regions(self, state: SweepState) -> list[dict]:
        """The regions over the offset per configuration (the file attribute ``regions_json``)."""
        from .roa import regions_record

        return regions_record(state)

    def maps(self, rows: dict[str, Row]) -> list:
        """The maps of a two-axis refinement per configuration ([] over the offset alone)."""
        from .roa2d import region_maps

        return region_maps(self.spec, rows, self.resolution) if self.resolution.plane else []

    def file_attrs(self, cases: list[Case], summary_only: bool) -> dict:
        """The sweep file's attributes that say what the sweep is (the store writes them first): the
        versions, the base scenario's text, the spec (``--resume`` compares it), the grid's seeds."""
        import datetime as _dt

        import piqp

        from ... import __version__
        from ...core.numerics import platform as numerics_platform
        from ...results.runfile import SCHEMA_VERSION

        spec = self.spec
        return {
            "auvsim_version": __version__,
            "schema_version": SCHEMA_VERSION,
            "scenario_yaml": spec.text,
            "scenario_name": str(spec.base.get("name", "")),
            "sweep_spec": spec.to_json(),
            "seed": int(spec.base.get("seed", 0)) if isinstance(spec.base.get("seed", 0), int) else 0,
            "seeds": json.dumps(sorted({c.seed for c in cases})),
            "n_grid_cases": len(cases),
            "summary_only": summary_only,
            "refine": self.refine,
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "piqp_version": piqp.__version__,
            "numerics_platform": numerics_platform(),
        }

    def grid_equivalent(self) -> int:
        """The cases of a full grid at the resolution over the sweep's span."""
        return grid_equivalent(self.spec, self.resolution)


def spec_from_file(f, source: str) -> SweepSpec:
    """The spec a sweep file stores (its attributes ``sweep_spec`` and ``scenario_yaml``), as the
    run that wrote it had it. Raises what reading it raises (``KeyError``, ``ValueError``, ...)."""
    from ...core import yamlsafe

    meta = json.loads(f.attrs["sweep_spec"])
    text = f.attrs["scenario_yaml"]
    base = yamlsafe.load(text) or {}
    base = dict(base) if isinstance(base, dict) else {}
    base.pop("sweep", None)
    axes = {k: list(v) for k, v in meta["axes"].items()}
    return SweepSpec(source, text, base, Path(source).parent, axes, int(meta["seeds"]))
