"""HDF5 results: owns the schema of a run (its datasets, dimension scales, CF attributes and
provenance), writing it atomically, and opening a results file back with checks. Where a result
may be written and its temporary file are :mod:`auvsim.results.outpath`.

A run file holds, at its root (or in a group, for a sweep's cases):

=========================  ==========  ==================================================
dataset                    shape       meaning
=========================  ==========  ==================================================
time_s                     (n,)        time of each control step
plant/state                (n, 6)      true u, w, q, theta, kappa, x_f
plant/altitude_m           (n,)        altitude above the floor (kappa + reference)
plant/position_m           (n, 2)      earth-frame x (along track) and z (up)
plant/floor_angle_rad      (n,)        sea-floor angle theta* under the vehicle
seafloor/height_m          (n,)        floor height under the vehicle, earth frame, up
measurement/y              (n, m)      sensor readings (altitude as altitude - reference)
estimate/state             (n, 6)      the controller's state estimate
estimate/covariance_diag   (n, 6)      diagonal of the EKF covariance
estimate/flags             (n,)        bits: 1 measurement gated, 2 not finite, 4 covariance repaired
estimate/nees              (n,)        (x_hat - x)' P^-1 (x_hat - x) against the true state (NaN: truth)
estimate/nis               (n,)        normalised innovation squared of the update (NaN: none)
control/beta_rad           (n,)        rudder angle applied over [t_k, t_k + dt)
control/input_weight       (n,)        P_c used at the step
solver/status              (n,)        PIQP status code (1 solved; see attribute codes)
solver/iterations          (n,)        PIQP iterations
solver/solve_time_s        (n,)        wall time of PIQP solve() alone
solver/slack               (n, 2)      slack of the softened pitch and altitude bounds
step_time_s                (n,)        wall time of the whole control step
summary                    group       attributes: every figure of the summary table
state_var, position,       (6,) (2,)   labels of the column dimensions (u ... x_f; x, z;
sensor, slack_bound        (m,) (2,)   sensor names; pitch, altitude): dimension scales
state_units                (6,)        unit of each state column
=========================  ==========  ==================================================

netCDF-4 compatible (issue 13): ``time_s`` and the label datasets are HDF5 dimension scales
attached to every dataset (:func:`attach_scales`), and every dataset has CF-style ``units``
and ``long_name``, so ``xarray.open_dataset(path, engine="h5netcdf", group="plant")`` or
``xarray.open_datatree(path, engine="h5netcdf")`` read a run without auvsim; files of 0.1.0
have neither and :func:`auvsim.open_run` reads both.

Attributes of the run group: ``end_reason``; ``reference_altitude_m`` (the reference
altitude above the floor, m) and ``beta_max_rad`` (the rudder bound), which files written
by auvsim 0.1.0 lack (readers fall back: see :mod:`auvsim.app.report.read`).

File attributes: ``auvsim_version``, ``schema_version``, ``kind`` ("run"),
``scenario_yaml``, ``scenario_name``, ``seed``, ``seed_streams``, ``created``,
``vehicle_yaml``, ``piqp_version``, ``numerics_platform`` (:func:`auvsim.core.numerics.platform`:
the library code paths that decide the last bits), ``nu_trim_revps``, ``vehicle_length_scale`` and
``vehicle_params_json`` (the parameters actually simulated, after scaling); ``scenario_set_json``
(a JSON object of dotted key -> value) when ``auvsim run --set`` changed keys of ``scenario_yaml``.
"""

from __future__ import annotations

import datetime as _dt
import json
from pathlib import Path

import numpy as np

from .. import __version__
from ..core import interrupt
from ..core.errors import OutputError, ResultsError
from ..loop import records
from .outpath import (  # noqa: F401 - the output names and temporary files, importable here as before
    JOURNAL_SUFFIX,
    MANIFEST,
    TEMP_SUFFIXES,
    Temp,
    check_output_path,
    inside_a_journal,
    journal_path,
    new_temp,
    read_manifest,
    replace_with_temp,
    side_file,
)
from .probe import probe_hdf5  # noqa: F401  (untrusted files are read through it: report, readers)

SCHEMA_VERSION = 1


# what h5py and numpy raise on a damaged file (SystemError: h5py's Cython lock, measured with a
# bit-flipped run file in tests/test_fuzz.py)
READ_ERRORS = (OSError, RuntimeError, KeyError, ValueError, TypeError, AttributeError, IndexError, SystemError)


# the run group's column dimensions and long names follow the records' declaration (auvsim.loop.records)
RUN_DIMS = records.DIMS


def _ds(group, name, data, units, long_name, **attrs):
    """One dataset with CF-style ``units`` and ``long_name``."""
    d = group.create_dataset(name, data=data)
    d.attrs["units"] = units
    d.attrs["long_name"] = long_name
    for k, v in attrs.items():
        d.attrs[k] = v
    return d


def _dimension_scales(
    g, sensor_names, state_names=records.PAPER_STATE_NAMES, state_units=records.PAPER_STATE_UNITS
) -> None:
    """The coordinates of a run group: ``time_s`` (written by the caller), and one label dataset
    per column dimension (state_var, position, sensor, slack_bound)."""
    g["time_s"].attrs["axis"] = "T"
    labels = {
        **RUN_DIMS,
        "state_var": tuple(state_names),
        "sensor": tuple(sensor_names),
        "state_units": tuple(state_units),
    }
    for dim, names in labels.items():
        # fixed-length UTF-8 (``_Encoding``: xarray decodes it to text): the same bytes in every file
        d = g.create_dataset(dim, data=np.array([n.encode() for n in names]))
        d.attrs["long_name"] = "unit of each state column" if dim == "state_units" else f"{dim} label"
        d.attrs["units"] = "1"
        d.attrs["_Encoding"] = "utf-8"


def attach_scales(g) -> None:
    """Make ``time_s`` and the label datasets of the run group ``g`` dimension scales and attach
    them to every dataset (the records' columns, :mod:`auvsim.loop.records`). Idempotent: references
    left stale by copying the group to another file (``h5py`` ``copy`` does not re-point them) are replaced."""
    import h5py

    if "state_var" not in g:  # a group written by auvsim 0.1.0, or a summary-only case
        return
    dims = ("time_s", *RUN_DIMS, "sensor") + (("horizon_step",) if "horizon_step" in g else ())
    column_dim = records.column_dims()
    for name in dims:
        for a in ("REFERENCE_LIST", "CLASS", "NAME"):
            if a in g[name].attrs:
                del g[name].attrs[a]
        g[name].make_scale(name)

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and name not in dims:
            if "DIMENSION_LIST" in obj.attrs:
                del obj.attrs["DIMENSION_LIST"]
            cols = (
                ("state_var",)
                if name == "state_units"
                else PREDICTION_DIMS.get(name) or ("time_s", column_dim.get(name))[: obj.ndim]
            )
            for i, dim in enumerate(cols):
                obj.dims[i].attach_scale(g[dim])

    g.visititems(visit)


# the CF layer of a run group: one variable per physical quantity over time_s, beside the grouped
# datasets (so that xarray.open_dataset(path) shows them flat); per state column and these
STATE_MEANING = {
    "u": "surge speed",
    "w": "heave speed (body z down)",
    "q": "pitch rate, positive nose up",
    "theta": "pitch relative to the sea floor, positive nose up",
    "kappa": "tracking error: altitude minus the reference altitude",
    "x_f": "sea-floor filter state",
    "theta_floor": "sea-floor angle under the vehicle",
    "delta": "actual stern-plane angle",
}
FLAT = (  # (name, source dataset, column or None, units or None: the source's, long name, standard name or "")
    ("altitude", "plant/altitude_m", None, "m", "altitude above the sea floor", "height_above_sea_floor"),
    ("x", "plant/position_m", 0, "m", "earth-frame position along track", ""),
    ("z", "plant/position_m", 1, "m", "earth-frame height of the vehicle, up", ""),
    ("floor_angle", "plant/floor_angle_rad", None, "rad", "sea-floor angle under the vehicle", ""),
    ("beta", "control/beta_rad", None, "rad", "input applied over the step (rudder, stern-plane command)", ""),
    ("solve_time", "solver/solve_time_s", None, "s", "wall time of the QP solve", ""),
    ("nees", "estimate/nees", None, "1", "normalised estimation error squared", ""),
)


def _flat_layer(g, tr, reference_altitude_m: float) -> None:
    """One variable per physical quantity, each with one UDUNITS ``units``, ``long_name`` and a
    CF ``standard_name`` where the CF table has one, over the run group's ``time_s``: the true and
    the estimated state by component, and :data:`FLAT`. CF 1.8 readers and ``xarray.open_dataset``
    see these; auvsim's own readers use the grouped datasets."""
    names = getattr(tr, "state_names", records.PAPER_STATE_NAMES)
    units = getattr(tr, "state_units", records.PAPER_STATE_UNITS)
    for j, (n, u) in enumerate(zip(names, units)):
        meaning = STATE_MEANING.get(n, n)
        _ds(g, n, tr.state[:, j], u, f"true {meaning}")
        _ds(g, f"estimate_{n}", tr.estimate[:, j], u, f"estimated {meaning}")
    for name, src, col, unit, long_name, std in FLAT:
        a = g[src][()]
        _ds(g, name, a if col is None else a[:, col], unit, long_name, **({"standard_name": std} if std else {}))


# the plan of each step (output.predictions): datasets over (time_s, horizon_step[, state_var])
PREDICTION_DIMS = {
    "prediction/beta_rad": ("time_s", "horizon_step"),
    "prediction/state": ("time_s", "horizon_step", "state_var"),
}


def _predictions(g, tr) -> None:
    """``prediction/beta_rad`` (n, N) and ``prediction/state`` (n, N, nx) with the horizon's dimension
    scale ``horizon_step`` (1 .. N: the plan's step i is applied over [t + (i-1) dt, t + i dt), its
    state is predicted at t + i dt), when the run recorded them; NaN where the step's QP was not solved."""
    pred = getattr(tr, "predictions", None)
    if not pred:
        return
    N = pred["beta_rad"].shape[1]
    d = g.create_dataset("horizon_step", data=np.arange(1, N + 1, dtype=np.int32))
    d.attrs["long_name"] = "steps ahead in the plan"
    d.attrs["units"] = "1"
    units = getattr(tr, "state_units", records.PAPER_STATE_UNITS)
    _ds(g, "prediction/beta_rad", pred["beta_rad"], "rad", "planned input, i steps ahead (the step's QP solution)")
    _ds(
        g,
        "prediction/state",
        pred["state"],
        ",".join(units),
        "predicted state, i steps ahead (the internal model)",
        columns=",".join(getattr(tr, "state_names", records.PAPER_STATE_NAMES)),
    )


def write_run_group(g, tr, summary: dict, reference_altitude_m: float, beta_max_rad: float) -> None:
    """Write the datasets of one run into the h5py group ``g``, and as attributes of ``g`` what a
    reader needs besides them: the end reason, the reference altitude and the rudder bound.
    The group is netCDF-4 compatible: dimension scales ``time_s``, ``state_var``, ``position``,
    ``sensor``, ``slack_bound`` and CF-style ``units`` and ``long_name`` on every variable."""
    names = tr.sensor_names
    snames = getattr(tr, "state_names", records.PAPER_STATE_NAMES)
    sunits = getattr(tr, "state_units", records.PAPER_STATE_UNITS)
    derived = {}
    for d in records.DERIVED:
        derived.setdefault(d.after, []).append(d)
    for r in records.RECORDS:
        labels = r.labels(names, snames)
        _ds(
            g,
            r.path,
            getattr(tr, r.name),
            r.unit_text(names, sunits),
            r.long_name,
            **({"columns": ",".join(labels)} if labels else {}),
            **r.attrs,
        )
        if r.name == "time_s":
            _dimension_scales(g, names, snames, sunits)
        for d in derived.get(r.name, ()):
            _ds(g, d.path, d.compute(tr, reference_altitude_m), d.units, d.long_name, **d.attrs)
    _flat_layer(g, tr, reference_altitude_m)
    _predictions(g, tr)
    attach_scales(g)
    from .h5io import put_attrs

    put_attrs(g.create_group("summary"), summary)
    g.attrs["end_reason"] = tr.end_reason
    g.attrs["noise_states"] = ",".join(getattr(tr, "noise_states", ()))  # the states of estimate/nees_noise_states
    g.attrs["reference_altitude_m"] = float(reference_altitude_m)
    g.attrs["beta_max_rad"] = float(beta_max_rad)


def provenance(scenario_text: str, sc, vehicle_text: str, nu_trim: float, vehicle=None) -> dict:
    """File attributes that make a run reproducible: versions, scenario and vehicle text, seeds;
    ``vehicle`` the parameters in use (the vehicle model's ``as_dict`` of them)."""
    import piqp

    from ..core.numerics import platform as numerics_platform
    from ..loop.system import SEED_STREAMS
    from ..vehicle.models import VEHICLES

    as_dict = VEHICLES[sc.vehicle_ref.model].as_dict

    created = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    what = f"auvsim run of the scenario {sc.name}" + (f": {sc.description}" if getattr(sc, "description", "") else "")
    return {
        # CF 1.8 (section 2.6) global attributes
        "Conventions": "CF-1.8",
        "title": what,
        "history": f"{created} auvsim {__version__}: closed-loop simulation of {sc.name}",
        "source": f"auvsim {__version__}, closed-loop MPC simulation of an underwater vehicle (vehicle model "
        f"{sc.vehicle_ref.model})",
        "references": "Model Predictive Control with State Dependent Input Weight: an Application to Underwater "
        "Vehicles (the seed paper); docs/model.md of auvsim",
        "auvsim_version": __version__,
        "schema_version": SCHEMA_VERSION,
        "scenario_yaml": scenario_text,
        "scenario_name": sc.name,
        "seed": int(sc.seed),
        "seed_streams": f"numpy.random.SeedSequence(seed).spawn({len(SEED_STREAMS)}): {', '.join(SEED_STREAMS)}",
        "created": created,
        "vehicle_yaml": vehicle_text,
        "piqp_version": piqp.__version__,
        "numerics_platform": numerics_platform(),
        "nu_trim_revps": float(nu_trim),
        "vehicle_length_scale": float(sc.vehicle_ref.length_scale),
        **({} if vehicle is None else {"vehicle_params_json": json.dumps(as_dict(vehicle))}),
    }


def write_run_file(
    path: Path, tr, summary: dict, attrs: dict, reference_altitude_m: float, beta_max_rad: float
) -> None:
    """Write a run to a temporary file beside ``path`` (created exclusively, :func:`new_temp`) and
    rename it when complete (:func:`replace_with_temp`)."""
    from . import h5io

    try:
        tmp = new_temp(path)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write results ({exc.strerror or exc})") from None
    try:
        with h5io.writing(tmp.path) as f:
            f.attrs["kind"] = "run"
            for k, v in attrs.items():
                f.attrs[k] = v
            write_run_group(f, tr, summary, reference_altitude_m, beta_max_rad)
        interrupt.check()  # Ctrl-C during the write: the temporary file goes, nothing is renamed
        replace_with_temp(tmp, path)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write results ({exc.strerror or exc})") from None
    finally:
        tmp.remove()


def attr_value(v):
    """An HDF5 attribute as Python: bytes decoded, numpy scalars as Python scalars."""
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v


def read_summary(g) -> dict:
    """The summary attributes of a run group as Python values."""
    return {k: attr_value(v) for k, v in g["summary"].attrs.items()}


def external_links(f, deep: bool = True) -> list[str]:
    """The names of the external links in the open HDF5 file ``f`` (none is followed): every
    link, or with ``deep`` false only the links at its root (for a sweep read from its
    ``cases`` table alone, whose case groups are never opened)."""
    import h5py

    found: list[str] = []

    def check(n, info):
        if info.type == h5py.h5l.TYPE_EXTERNAL:
            found.append(n.decode("utf-8", "replace"))

    (f.id.links.visit if deep else f.id.links.iterate)(check, info=True)
    return found


def open_results(path: str | Path, probe: bool = False, deep_links: bool = True):
    """Open an auvsim results file read-only, checking that it is one and of a known schema.
    ``probe``: first read it in a child process (see :func:`probe_hdf5`); ``deep_links``
    false: look for external links at the root only (see :func:`external_links`)."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise ResultsError(f"{path}: no such file" if not path.exists() else f"{path}: not a regular file")
    if probe:
        probe_hdf5(path)
    try:
        f = h5py.File(path, "r")
    except (OSError, RuntimeError, ValueError):
        raise ResultsError(f"{path}: not an HDF5 file (or truncated)") from None
    try:
        ver = f.attrs.get("schema_version")
        if "auvsim_version" not in f.attrs or ver is None:
            raise ResultsError(f"{path}: an HDF5 file, but not one written by auvsim (no auvsim_version attribute)")
        if isinstance(ver, (bool, np.bool_)) or not isinstance(ver, (int, np.integer)):
            raise ResultsError(f"{path}: schema_version is {ver!r}, expected a whole number")
        ext = external_links(f, deep_links)
        if ext:
            raise ResultsError(
                f"{path}: holds an external link to another file ({ext[0]}); auvsim does not follow them"
            )
        if int(ver) > SCHEMA_VERSION:
            raise ResultsError(
                f"{path}: written with results schema {int(ver)}, newer than this auvsim reads "
                f"({SCHEMA_VERSION}); upgrade auvsim"
            )
    except ResultsError:
        f.close()
        raise
    except READ_ERRORS:
        f.close()
        raise ResultsError(f"{path}: damaged HDF5 file (its attributes cannot be read)") from None
    return f
