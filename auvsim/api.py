"""auvsim as a library: the public API, re-exported from :mod:`auvsim` (see docs/api.md).

The command line is a thin layer over these functions: ``auvsim run`` is
:func:`load_scenario`, :func:`simulate` and :meth:`Result.save`; an in-process run gives
datasets bit-identical to the command's. Readers (:func:`open_run`, :func:`open_sweep`)
need the optional extra ``api`` (xarray, h5netcdf, pandas); see :mod:`auvsim.results.readers`.
"""

from __future__ import annotations

import copy
from pathlib import Path

from .app.validate import json_schema
from .core.errors import ScenarioError
from .scenario import Scenario, load_with_origin, variant
from .scenario import origin as _origin
from .scenario import with_origin as _with_origin

__all__ = ["Result", "ScenarioError", "Scenario", "load_scenario", "make_scenario", "variant", "simulate",
           "run_sweep", "json_schema"]
# one scenario to one result: auvsim.app.runner's, imported on first use (it loads the closed loop and numba)
_RUNNER = ("Result", "simulate")


def __getattr__(name):
    if name in _RUNNER:
        from .app import runner

        return getattr(runner, name)
    raise AttributeError(f"module 'auvsim.api' has no attribute {name!r}")


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file (the same checks and messages as ``auvsim run``);
    relative paths in it (vehicle file, floor CSV) are relative to its folder."""
    return load_with_origin(path)


def make_scenario(data: dict, base_dir: str | Path = ".", source: str = "<scenario>") -> Scenario:
    """Validate a scenario given as a mapping (as a scenario file would hold it); ``base_dir``
    resolves relative paths; ``source`` names it in messages. Raises ``ScenarioError``."""
    import yaml

    from .scenario import scenario_from_dict

    sc = scenario_from_dict(copy.deepcopy(data), source)
    text = yaml.safe_dump(data, sort_keys=False) if isinstance(data, dict) else ""
    return _with_origin(sc, data, text, Path(base_dir), source)


def _axes(offsets, set_: dict | None) -> dict:
    from .app.sweep.spec import OFFSET_KEY, parse_offsets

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

    from .results.readers import open_sweep
    from .app.sweep import run_sweep as _run
    from .app.sweep.executors import DaskExecutor, LocalExecutor
    from .app.sweep.spec import OFFSET_KEY, SweepSpec, load_sweep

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
    _run(spec, out, executor, summary_only, False, overwrite, refine,
         option_names=("the command auvsim sweep --resume", "overwrite=True"))
    df, _cases = open_sweep(out)
    return df
