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

__all__ = [
    "Result",  # noqa: F822 (lazy: the module's __getattr__ imports the runner on first use)
    "ScenarioError",
    "Scenario",
    "load_scenario",
    "make_scenario",
    "variant",
    "simulate",  # noqa: F822 (lazy, as Result)
    "run_sweep",
    "region_maps",
    "json_schema",
]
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
        axes[OFFSET_KEY] = (
            parse_offsets(offsets, "offsets") if isinstance(offsets, str) else [float(v) for v in offsets]
        )
    for k, v in (set_ or {}).items():
        axes[str(k)] = list(v) if isinstance(v, (list, tuple)) else [v]
    return axes


def _resolution_items(resolution) -> list[str]:
    """``resolution`` of :func:`run_sweep` as ``--resolution`` items: a number (the offset's, m), a
    mapping of axis to resolution, or the command's text."""
    if isinstance(resolution, dict):
        return [f"{k}={v}" for k, v in resolution.items()]
    if isinstance(resolution, (int, float)) and not isinstance(resolution, bool):
        return [repr(float(resolution))]
    if isinstance(resolution, str):
        return [resolution]
    raise ScenarioError(
        [
            f"resolution: expected a number (m), a mapping of axis to resolution or text such as "
            f"'0.5,initial.pitch_rad=0.05', got {resolution!r}"
        ]
    )


def run_sweep(
    sc_or_path,
    offsets=None,
    set: dict | None = None,
    seeds: int | None = None,  # noqa: A002
    workers: int | None = None,
    dask_client=None,
    output: str | Path | None = None,
    refine: bool = False,
    summary_only: bool = False,
    overwrite: bool = False,
    resolution=None,
    refine_regions=None,
):
    """Run a sweep like ``auvsim sweep`` and return its cases as a ``pandas.DataFrame`` (one row per
    case: the axes, seed, verdict and summary figures; ``df.attrs["path"]`` the file).

    ``sc_or_path``: a scenario file (its ``sweep:`` section applies; arguments override it) or a
    :class:`Scenario`; ``offsets``: "START:STOP:STEP" or a list (m); ``set``: dotted key -> values;
    ``seeds``: repetitions; ``workers`` local processes, or ``dask_client`` (a
    ``dask.distributed.Client`` or a scheduler address); ``output``: the HDF5 file (default: a
    temporary folder); ``resolution`` (with ``refine``): what the refinement refines to, as
    ``--resolution``: a number (the offset's, m; default 1), or ``{"initial.offset_m": 0.5,
    "initial.pitch_rad": 0.05}`` for a region over two axes (:func:`region_maps` reads it);
    ``refine_regions``: the regions whose boundaries it follows, as ``--refine-regions`` (names of
    "attraction", "safe", "smooth", a list or comma-separated, or "all"; default "attraction")."""
    import os
    import tempfile

    from .app.sweep import run_sweep as _run
    from .app.sweep.executors import DaskExecutor, LocalExecutor
    from .app.sweep.spec import OFFSET_KEY, SweepSpec, load_sweep
    from .results.readers import open_sweep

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
    res = None
    if (resolution is not None or refine_regions is not None) and not refine:
        raise ScenarioError(["resolution, refine_regions: what refine=True refines; give refine=True too"])
    if refine:
        from .app.sweep.roa2d import REGIONS, Resolution, parse_regions, parse_resolution

        names = (
            refine_regions
            if isinstance(refine_regions, str) or refine_regions is None
            else ",".join(map(str, refine_regions))
        )
        follow = REGIONS[:1] if names is None else parse_regions(names, "refine_regions")
        res = (
            Resolution(follow=follow)
            if resolution is None
            else parse_resolution(_resolution_items(resolution), spec, "resolution", follow)
        )
    if workers is not None and dask_client is not None:
        raise ScenarioError(["workers and dask_client: give one or the other"])
    if dask_client is not None:
        address = dask_client if isinstance(dask_client, str) else dask_client.scheduler.address
        executor = DaskExecutor(address)
    else:
        executor = LocalExecutor(workers or os.cpu_count() or 1)
    out = Path(output) if output is not None else Path(tempfile.mkdtemp(prefix="auvsim-sweep-")) / "sweep.h5"
    _run(
        spec,
        out,
        executor,
        summary_only,
        False,
        overwrite,
        refine,
        option_names=("the command auvsim sweep --resume", "overwrite=True"),
        resolution=res,
    )
    df, _cases = open_sweep(out)
    return df


def region_maps(sweep) -> list[dict]:
    """The regions over two axes of a sweep refined with a second axis' resolution (``auvsim sweep
    --refine --resolution KEY=R``, or :func:`run_sweep` with ``resolution``), one dict per
    configuration: ``config`` (the other axes' values), ``axes`` (the offset's key and the second
    one), ``units``, ``area_units`` (e.g. "m rad"), ``resolution`` and ``cell`` (arrays (2,): the
    resolution asked for and the largest cell a refined boundary crosses), ``follow`` (the regions
    whose boundaries were refined), ``cases`` and ``grid_cases`` (run for the configuration; a full
    grid at the resolution), and
    per region ("attraction", "safe", "smooth"): ``area[region]`` (the estimate),
    ``area_bounds[region]`` (array (2,): the cells wholly in the region, and those plus the cells its
    boundary crosses), ``boundary[region]`` (array (n, 2, 2): segments ``[[x0, y0], [x1, y1]]`` in
    the axes' units, each across a cell the boundary crosses).

    ``sweep``: the sweep file, or the DataFrame :func:`run_sweep` or :func:`open_sweep` returns. A
    sweep without such maps (not refined over two axes, or not complete) is a ``ResultsError``."""
    import json

    import numpy as np

    from .app.sweep.roa2d import REGIONS
    from .core.errors import ResultsError

    if isinstance(sweep, (str, Path)):
        from .results.runfile import attr_value, open_results

        f = open_results(sweep)
        try:
            if attr_value(f.attrs.get("kind")) != "sweep":
                raise ResultsError(f"{sweep}: not a sweep file")
            text, where = attr_value(f.attrs.get("region_maps_json")), str(sweep)
        finally:
            f.close()
    elif hasattr(sweep, "attrs"):
        text, where = sweep.attrs.get("region_maps_json"), str(sweep.attrs.get("path", "the sweep"))
    else:
        raise TypeError(f"region_maps: expected a sweep file or the DataFrame of a sweep, got {type(sweep).__name__}")
    if not isinstance(text, str):
        raise ResultsError(
            f"{where}: no regions over two axes (a complete sweep run with --refine --resolution "
            "KEY=R, KEY an initial-state axis, has them)"
        )
    try:
        out = []
        for m in json.loads(text):
            regions = m["regions"]
            out.append(
                {
                    "config": dict(m["config"]),
                    "axes": tuple(m["axes"]),
                    "units": tuple(m["units"]),
                    "area_units": str(m["area_units"]),
                    "resolution": np.asarray(m["resolution"], dtype=float),
                    "cell": np.asarray(m["cell"], dtype=float),
                    "follow": tuple(m["follow"]),
                    "cases": int(m["cases"]),
                    "grid_cases": int(m["grid_cases"]),
                    "area": {r: float(regions[r]["area"]) for r in REGIONS},
                    "area_bounds": {
                        r: np.array([regions[r]["area_min"], regions[r]["area_max"]], dtype=float) for r in REGIONS
                    },
                    "boundary": {r: np.asarray(regions[r]["boundary"], dtype=float).reshape(-1, 2, 2) for r in REGIONS},
                }
            )
    except (ValueError, KeyError, TypeError) as exc:
        raise ResultsError(f"{where}: attribute region_maps_json is damaged ({type(exc).__name__}: {exc})") from None
    return out
