"""Reading results files into the data ecosystem: a run group as an ``xarray.Dataset``, a sweep's
table as a ``pandas.DataFrame`` (needs the optional extra ``api``: xarray, h5netcdf, pandas).

Works for files of every auvsim version (0.1.0 files have no dimension scales: the dimensions
come from the records' declaration, :mod:`auvsim.loop.records`, and the ``columns`` attributes). Variables are
named by their path in the file with ``/`` replaced by ``_`` (``plant/state`` -> ``plant_state``).
"""

from __future__ import annotations

from pathlib import Path

from ..loop import records
from .runfile import PREDICTION_DIMS, RUN_DIMS, ResultsError, attr_value, open_results

__all__ = ["open_run", "open_sweep", "SweepCases"]

_LABELS = set(RUN_DIMS) | {"sensor", "state_units", "time_s", "horizon_step"}
SUMMARY_TABLE = "cases_summary"  # a summary-only sweep's summaries, a record each (auvsim >= 0.2.1)


def _import_xarray():
    try:
        import xarray
    except ImportError:
        raise ImportError("auvsim.open_run and open_sweep need xarray: pip install 'auvsim[api]'") from None
    return xarray


def group_dataset(g, file_attrs: dict):
    """The run group ``g`` (h5py) as an ``xarray.Dataset``: every dataset as a variable over
    ``time_s`` (and its column dimension) with its attributes; the file's and the group's
    attributes and the summary figures (as ``summary.<name>``) as the dataset's attributes."""
    import h5py

    xr = _import_xarray()
    if not isinstance(g.get("time_s"), h5py.Dataset):
        raise ResultsError(f"{g.file.filename}: {g.name}: no time_s dataset (not a run group)")
    column_dim, long_names = records.column_dims(), records.long_names()
    variables, coords = {}, {"time_s": ("time_s", g["time_s"][()], _attrs(g["time_s"], long_names.get("time_s")))}

    def visit(name, obj):
        if not isinstance(obj, h5py.Dataset) or name in _LABELS:
            return
        a = obj[()]
        dims = PREDICTION_DIMS.get(name) or ("time_s", column_dim.get(name, f"{name.replace('/', '_')}_col"))[: a.ndim]
        variables[name.replace("/", "_")] = (dims, a, _attrs(obj, long_names.get(name)))
        if name in column_dim and "columns" in obj.attrs and column_dim[name] not in coords:
            coords[column_dim[name]] = (column_dim[name], str(attr_value(obj.attrs["columns"])).split(","))

    g.visititems(visit)
    if isinstance(g.get("horizon_step"), h5py.Dataset):  # output.predictions: the plan's steps ahead
        coords["horizon_step"] = ("horizon_step", g["horizon_step"][()])
    ds = xr.Dataset(variables, coords=coords)
    if "state_var" in ds.dims:  # the file's units of the state columns (0.1.0 files: the default vehicle's)
        from ..vehicle.state import STATE_UNITS

        units = (
            [str(attr_value(v)) for v in g["state_units"][()]]
            if isinstance(g.get("state_units"), h5py.Dataset)
            else list(STATE_UNITS)
        )
        ds = ds.assign_coords(state_units=("state_var", units))
    attrs = {k: attr_value(v) for k, v in file_attrs.items()}
    attrs.update({k: attr_value(v) for k, v in g.attrs.items() if k not in ("row",)})
    if isinstance(g.get("summary"), h5py.Group):
        attrs.update({f"summary.{k}": attr_value(v) for k, v in g["summary"].attrs.items()})
    ds.attrs.update(attrs)
    return ds


def _attrs(d, long_name: str | None) -> dict:
    """The dataset's attributes; its declared ``long_name`` where the file has none (0.1.0)."""
    skip = {"DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME", "DIMENSION_LABELS"}
    out = {k: attr_value(v) for k, v in d.attrs.items() if k not in skip}
    if "long_name" not in out and long_name is not None:
        out["long_name"] = long_name
    return out


def open_run(path: str | Path):
    """A run file (any auvsim version) as an ``xarray.Dataset``, loaded into memory: variables
    ``plant_state`` (time_s, state_var), ``control_beta_rad`` (time_s), ... with ``units`` and
    ``long_name``; coordinates ``time_s`` (s), ``state_var``, ``position``, ``sensor``, ``slack_bound``."""
    f = open_results(path)
    try:
        kind = attr_value(f.attrs.get("kind"))
        if kind != "run":
            raise ResultsError(f"{path}: a {kind!r} file, not a run file (open_sweep reads sweeps)")
        return group_dataset(f, dict(f.attrs))
    finally:
        f.close()


class SweepCases:
    """The per-case data of a sweep file: ``cases[key]`` is the case's run group as an
    ``xarray.Dataset`` (see :func:`open_run`); ``keys()`` the cases with data; ``len`` and
    iteration over keys. Each access opens the file read-only."""

    def __init__(self, path: Path, keys: list[str]):
        self.path = Path(path)
        self._keys = keys

    def keys(self) -> list[str]:
        """The case keys that have a data group (all cases unless the sweep was summary-only)."""
        return list(self._keys)

    def __len__(self) -> int:
        return len(self._keys)

    def __iter__(self):
        return iter(self._keys)

    def __getitem__(self, key: str):
        f = open_results(self.path)
        try:
            g = f["cases_data"].get(key)
            if g is None:
                raise KeyError(key)
            return group_dataset(g, dict(f.attrs))
        finally:
            f.close()


def open_sweep(path: str | Path):
    """A sweep file as ``(cases, data)``: ``cases`` a ``pandas.DataFrame`` of the case table (one
    row per finished case, indexed by case key: the axes by dotted name, ``rep``, ``seed``,
    ``verdict``, the summary figures; units in ``cases.attrs["units"]``; the regions of attraction,
    safe and smooth of every configuration as lists of ``[lo, hi]`` intervals, with the paper's
    offsets' membership, in ``cases.attrs["regions"]``), ``data`` a
    :class:`SweepCases` giving each case's run group as an ``xarray.Dataset``."""
    import json

    try:
        import pandas as pd
    except ImportError:
        raise ImportError("auvsim.open_sweep needs pandas: pip install 'auvsim[api]'") from None
    f = open_results(path)
    try:
        if attr_value(f.attrs.get("kind")) != "sweep":
            raise ResultsError(f"{path}: not a sweep file (open_run reads runs)")
        table = f["cases"][:]
        units = json.loads(attr_value(f["cases"].attrs.get("field_units", "{}")))
        keys_with_data = [k for k, g in f["cases_data"].items() if "time_s" in g]
        attrs = {k: attr_value(v) for k, v in f.attrs.items()}
    finally:
        f.close()
    cols = {n: [attr_value(v) for v in table[n]] for n in table.dtype.names}
    df = pd.DataFrame(cols)
    df = df[df["key"] != ""].set_index("key")
    df.attrs.update({"path": str(path), "units": units, **attrs})
    if isinstance(attrs.get("regions_json"), str):  # regions as interval lists per configuration (auvsim >= 0.2.1)
        try:
            df.attrs["regions"] = json.loads(attrs["regions_json"])
        except ValueError:
            raise ResultsError(f"{path}: attribute regions_json is not JSON; the file is damaged") from None
    return df, SweepCases(Path(path), [k for k in df.index if k in set(keys_with_data)])


def case_summaries(f) -> dict[str, dict]:
    """Every case's summary in an open sweep file, by key: a record of :data:`SUMMARY_TABLE`, or
    the attributes of the case group's ``summary`` (a case with data, an error case, a file of
    auvsim 0.2). A case without a summary is left out."""
    out: dict[str, dict] = {}
    d = f.get(SUMMARY_TABLE)
    if d is not None:
        table = d[:]
        names = table.dtype.names[1:]
        cols = [[v.decode() if isinstance(v, bytes) else v for v in table[n].tolist()] for n in names]
        for key, *vals in zip(table["key"].tolist(), *cols):
            out[key.decode()] = dict(zip(names, vals))
    for key, g in f["cases_data"].items():
        if key not in out and "summary" in g:
            out[key] = {
                k: (v.decode() if isinstance(v, bytes) else v.item() if hasattr(v, "item") else v)
                for k, v in g["summary"].attrs.items()
            }
    return out
