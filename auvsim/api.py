"""auvsim as a library: the public API, re-exported from :mod:`auvsim` (see docs/api.md).

The command line is a thin layer over these functions: ``auvsim run`` is
:func:`load_scenario`, :func:`simulate` and :meth:`Result.save`; an in-process run gives
datasets bit-identical to the command's. Readers (:func:`open_run`, :func:`open_sweep`)
need the optional extra ``api`` (xarray, h5netcdf, pandas); see :mod:`auvsim.api_read`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

from .errors import ScenarioError
from .scenario import Scenario

__all__ = ["Result", "ScenarioError", "Scenario", "load_scenario", "make_scenario", "variant", "simulate",
           "run_sweep", "json_schema"]


def _with_origin(sc: Scenario, data: dict, text: str, base_dir: Path, source: str) -> Scenario:
    sc._origin = (copy.deepcopy(data), text, Path(base_dir), source)
    return sc


def _origin(sc: Scenario) -> tuple:
    """(data, text, base_dir, source) of a scenario; one validated elsewhere is dumped to a mapping."""
    if sc._origin is not None:
        return sc._origin
    import yaml

    data = sc.model_dump(mode="json", exclude_none=True)
    return data, yaml.safe_dump(data, sort_keys=False), Path("."), "<scenario>"


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file (the same checks and messages as ``auvsim run``);
    relative paths in it (vehicle file, floor CSV) are relative to its folder."""
    from .scenario import load_scenario as _load
    from .scenario import parse_yaml

    path = Path(path)
    sc, text = _load(path)
    return _with_origin(sc, parse_yaml(text, str(path)), text, path.parent, str(path))


def make_scenario(data: dict, base_dir: str | Path = ".", source: str = "<scenario>") -> Scenario:
    """Validate a scenario given as a mapping (as a scenario file would hold it); ``base_dir``
    resolves relative paths; ``source`` names it in messages. Raises ``ScenarioError``."""
    import yaml

    from .scenario import scenario_from_dict

    sc = scenario_from_dict(copy.deepcopy(data), source)
    text = yaml.safe_dump(data, sort_keys=False) if isinstance(data, dict) else ""
    return _with_origin(sc, data, text, Path(base_dir), source)


def variant(sc: Scenario, changes: dict) -> Scenario:
    """``sc`` with ``changes`` (dotted key -> value) set, validated again like a sweep's case:
    every problem at once as a ``ScenarioError``."""
    import yaml

    from .scenario import scenario_from_dict
    from .sweep.spec import set_dotted

    data, _text, base_dir, source = _origin(sc)
    data = copy.deepcopy(data)
    problems = []
    for k, v in changes.items():
        try:
            set_dotted(data, str(k), v)
        except ScenarioError as exc:
            problems.extend(f"{source}: {p}" for p in exc.problems)
    if problems:
        raise ScenarioError(problems)
    out = scenario_from_dict(copy.deepcopy(data), source)
    return _with_origin(out, data, yaml.safe_dump(data, sort_keys=False), base_dir, source)


@dataclass
class Result:
    """One simulated run: the scenario, its trajectory (:class:`auvsim.loop.Trajectory`,
    time-major arrays of ``n`` rows), the summary figures (dict, SI units; keys as in the
    results file's ``summary`` group) and the provenance (the results file's attributes)."""

    scenario: Scenario
    trajectory: object
    summary: dict
    provenance: dict

    def save(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write the results file ``auvsim run`` writes (atomically); refuses an existing file
        unless ``overwrite``. Returns the path."""
        from .results import check_output_path, write_run_file

        path = Path(path)
        check_output_path(path, overwrite)
        sc = self.scenario
        write_run_file(path, self.trajectory, dict(self.summary), self.provenance, sc.reference.altitude_m,
                       sc.controller.beta_max_rad)
        return path

    def to_xarray(self):
        """The run as an ``xarray.Dataset``, as :func:`open_run` reads it from the saved file."""
        import tempfile

        from .api_read import open_run

        with tempfile.TemporaryDirectory() as d:
            ds = open_run(self.save(Path(d) / "run.h5"))
            return ds.load()


def simulate(sc: Scenario, progress=None, system=None) -> Result:
    """Run the closed loop of ``sc`` in this process. ``progress(k, n)`` is called every 100
    steps; ``system`` (advanced): the loop already built by :func:`auvsim.system.build`."""
    from .results import provenance
    from .runner import simulate_scenario

    _data, text, base_dir, source = _origin(sc)
    tr, summary, system = simulate_scenario(sc, base_dir, source, progress=progress, system=system)
    attrs = provenance(text, sc, system.vehicle_text, system.nu_trim, system.vehicle)
    return Result(sc, tr, summary, attrs)


def _axes(offsets, set_: dict | None) -> dict:
    from .sweep.spec import OFFSET_KEY, parse_offsets

    axes = {}
    if offsets is not None:
        axes[OFFSET_KEY] = parse_offsets(offsets, "offsets") if isinstance(offsets, str) else [float(v) for v in offsets]
    for k, v in (set_ or {}).items():
        axes[str(k)] = list(v) if isinstance(v, (list, tuple)) else [v]
    return axes


def run_sweep(sc_or_path, offsets=None, set: dict | None = None, seeds: int | None = None,  # noqa: A002
              workers: int | None = None, dask_client=None, output: str | Path | None = None,
              refine: bool = False, summary_only: bool = False, overwrite: bool = False):
    """Run a sweep like ``auvsim sweep`` and return its cases as a ``pandas.DataFrame`` (one row per
    case: the axes, seed, verdict and summary figures; ``df.attrs["path"]`` the file).

    ``sc_or_path``: a scenario file (its ``sweep:`` section applies; arguments override it) or a
    :class:`Scenario`; ``offsets``: "START:STOP:STEP" or a list (m); ``set``: dotted key -> values;
    ``seeds``: repetitions; ``workers`` local processes, or ``dask_client`` (a
    ``dask.distributed.Client`` or a scheduler address); ``output``: the HDF5 file (default: a
    temporary folder)."""
    import os
    import tempfile

    from .api_read import open_sweep
    from .sweep import run_sweep as _run
    from .sweep.executors import DaskExecutor, LocalExecutor
    from .sweep.spec import OFFSET_KEY, SweepSpec, load_sweep

    if isinstance(sc_or_path, Scenario):
        data, text, base_dir, source = _origin(sc_or_path)
        spec = SweepSpec(source, text, copy.deepcopy(data), base_dir, {}, 1)
    else:
        spec = load_sweep(Path(sc_or_path), None, [], None)
    axes = {**spec.axes, **_axes(offsets, set)}
    if OFFSET_KEY in axes:
        axes = {OFFSET_KEY: axes.pop(OFFSET_KEY), **axes}
    spec.axes = axes
    spec.seeds = int(seeds) if seeds is not None else spec.seeds
    if workers is not None and dask_client is not None:
        raise ScenarioError(["workers and dask_client: give one or the other"])
    if dask_client is not None:
        address = dask_client if isinstance(dask_client, str) else dask_client.scheduler.address
        executor = DaskExecutor(address)
    else:
        executor = LocalExecutor(workers or os.cpu_count() or 1)
    out = Path(output) if output is not None else Path(tempfile.mkdtemp(prefix="auvsim-sweep-")) / "sweep.h5"
    _run(spec, out, executor, summary_only, False, overwrite, refine)
    df, _cases = open_sweep(out)
    return df


def json_schema(kind: str = "scenario") -> dict:
    """The JSON Schema of scenario files (``kind`` "scenario", from the registered sea floors and
    controllers) or of vehicle files ("vehicle")."""
    if kind == "scenario":
        from .scenario import scenario_model

        schema = scenario_model().model_json_schema()
        schema["title"] = "auvsim scenario"
        schema["properties"]["sweep"] = {
            "type": "object", "additionalProperties": False,
            "description": "the axes of `auvsim sweep` (the command line overrides them)",
            "properties": {"offsets": {"description": "initial offsets [m]: START:STOP:STEP or a list",
                                       "anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "number"}}]},
                           "set": {"type": "object", "description": "dotted scenario key -> list of values"},
                           "seeds": {"type": "integer", "minimum": 1, "description": "repetitions per case"}}}
    elif kind == "vehicle":
        from .vehicle import VehicleSpec

        schema = VehicleSpec.model_json_schema()
        schema["title"] = "auvsim vehicle"
    else:
        raise ValueError(f"kind: expected 'scenario' or 'vehicle', got {kind!r}")
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return schema
