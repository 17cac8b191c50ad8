"""HDF5 results: the schema of a run, written atomically, and read back with checks.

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
``vehicle_params_json`` (the parameters actually simulated, after scaling).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from pathlib import Path

import numpy as np

from .. import __version__

from ..core import interrupt
from ..core.errors import OutputError, ResultsError
from .probe import probe_hdf5  # noqa: F401  (untrusted files are read through it: report, readers)
from ..world.sensors import SENSOR_UNITS
from ..vehicle.state import IK, STATE_NAMES, STATE_UNITS

SCHEMA_VERSION = 1


# what h5py and numpy raise on a damaged file (SystemError: h5py's Cython lock, measured with a
# bit-flipped run file in tests/test_fuzz.py)
READ_ERRORS = (OSError, RuntimeError, KeyError, ValueError, TypeError, AttributeError, IndexError, SystemError)


# dimensions of a run group (netCDF-4 dimension scales): name -> labels; the time coordinate is time_s
RUN_DIMS = {"state_var": STATE_NAMES, "position": ("x", "z"), "slack_bound": ("pitch", "altitude")}
# the column dimension of each 2-D dataset of a run group (the first is time_s)
RUN_COLUMN_DIM = {"plant/state": "state_var", "plant/position_m": "position", "measurement/y": "sensor",
                  "estimate/state": "state_var", "estimate/covariance_diag": "state_var", "solver/slack": "slack_bound"}
RUN_LONG_NAMES = {
    "time_s": "time of the control step", "plant/state": "true state", "plant/altitude_m": "altitude above the sea floor",
    "plant/position_m": "earth-frame position", "plant/floor_angle_rad": "sea-floor angle under the vehicle",
    "seafloor/height_m": "sea-floor height under the vehicle", "measurement/y": "sensor readings",
    "estimate/state": "state estimate", "estimate/covariance_diag": "diagonal of the estimate covariance",
    "estimate/flags": "estimator flags", "estimate/nees": "normalised estimation error squared against the true state",
    "estimate/nis": "normalised innovation squared of the step's update",
    "control/beta_rad": "rudder angle applied over the step", "control/input_weight": "input weight P_c of the step",
    "solver/status": "PIQP status code", "solver/iterations": "PIQP iterations",
    "solver/solve_time_s": "wall time of the QP solve", "solver/slack": "slack of the softened pitch and altitude bounds",
    "step_time_s": "wall time of the whole control step"}


def _ds(group, name, data, units, **attrs):
    """One dataset with CF-style ``units`` and ``long_name`` (from :data:`RUN_LONG_NAMES`)."""
    d = group.create_dataset(name, data=data)
    d.attrs["units"] = units
    d.attrs["long_name"] = RUN_LONG_NAMES[name]
    for k, v in attrs.items():
        d.attrs[k] = v
    return d


def _dimension_scales(g, sensor_names) -> None:
    """The coordinates of a run group: ``time_s`` (written by the caller), and one label dataset
    per column dimension (state_var, position, sensor, slack_bound)."""
    g["time_s"].attrs["axis"] = "T"
    labels = {**RUN_DIMS, "sensor": tuple(sensor_names), "state_units": STATE_UNITS}
    for dim, names in labels.items():
        # fixed-length UTF-8 (``_Encoding``: xarray decodes it to text): the same bytes in every file
        d = g.create_dataset(dim, data=np.array([n.encode() for n in names]))
        d.attrs["long_name"] = "unit of each state column" if dim == "state_units" else f"{dim} label"
        d.attrs["units"] = "1"
        d.attrs["_Encoding"] = "utf-8"


def attach_scales(g) -> None:
    """Make ``time_s`` and the label datasets of the run group ``g`` dimension scales and attach
    them to every dataset (:data:`RUN_COLUMN_DIM`). Idempotent: references left stale by copying
    the group to another file (``h5py`` ``copy`` does not re-point them) are replaced."""
    import h5py

    if "state_var" not in g:  # a group written by auvsim 0.1.0, or a summary-only case
        return
    dims = ("time_s", *RUN_DIMS, "sensor")
    for name in dims:
        for a in ("REFERENCE_LIST", "CLASS", "NAME"):
            if a in g[name].attrs:
                del g[name].attrs[a]
        g[name].make_scale(name)

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and name not in dims:
            if "DIMENSION_LIST" in obj.attrs:
                del obj.attrs["DIMENSION_LIST"]
            cols = ("state_var",) if name == "state_units" else ("time_s", RUN_COLUMN_DIM.get(name))[: obj.ndim]
            for i, dim in enumerate(cols):
                obj.dims[i].attach_scale(g[dim])

    g.visititems(visit)


def write_run_group(g, tr, summary: dict, reference_altitude_m: float, beta_max_rad: float) -> None:
    """Write the datasets of one run into the h5py group ``g``, and as attributes of ``g`` what a
    reader needs besides them: the end reason, the reference altitude and the rudder bound.
    The group is netCDF-4 compatible: dimension scales ``time_s``, ``state_var``, ``position``,
    ``sensor``, ``slack_bound`` and CF-style ``units`` and ``long_name`` on every variable."""
    from ..estimation.flags import ESTIMATOR_FLAGS
    from ..mpc.base import STATUS_NAMES

    cols = ",".join(STATE_NAMES)
    units = ",".join(STATE_UNITS)
    alt = tr.state[:, IK] + reference_altitude_m
    _ds(g, "time_s", tr.time_s, "s")
    _dimension_scales(g, tr.sensor_names)
    _ds(g, "plant/state", tr.state, units, columns=cols)
    _ds(g, "plant/altitude_m", alt, "m")
    _ds(g, "plant/position_m", tr.position_m, "m", columns="x,z", note="earth frame, x along track, z up")
    _ds(g, "plant/floor_angle_rad", tr.floor_angle_rad, "rad")
    _ds(g, "seafloor/height_m", tr.position_m[:, 1] - alt, "m", note="earth frame, up, under the vehicle")
    _ds(g, "measurement/y", tr.measurement, ",".join(SENSOR_UNITS[n] for n in tr.sensor_names),
        columns=",".join(tr.sensor_names), note="altitude reported as altitude minus reference")
    _ds(g, "estimate/state", tr.estimate, units, columns=cols)
    _ds(g, "estimate/covariance_diag", tr.covariance_diag, ",".join(f"({u})^2" for u in STATE_UNITS), columns=cols)
    _ds(g, "estimate/flags", tr.est_flags, "1", codes=json.dumps({str(k): v for k, v in ESTIMATOR_FLAGS.items()}),
        note="bit field per step")
    _ds(g, "estimate/nees", tr.nees, "1")
    _ds(g, "estimate/nis", tr.nis, "1")
    _ds(g, "control/beta_rad", tr.beta_rad, "rad")
    _ds(g, "control/input_weight", tr.input_weight, "m^2/rad^2")
    _ds(g, "solver/status", tr.status, "1", codes=json.dumps(STATUS_NAMES))
    _ds(g, "solver/iterations", tr.iterations, "1")
    _ds(g, "solver/solve_time_s", tr.solve_time_s, "s")
    _ds(g, "solver/slack", tr.slack, "rad,m", columns="pitch,altitude")
    _ds(g, "step_time_s", tr.step_time_s, "s")
    attach_scales(g)
    from .h5io import put_attrs

    put_attrs(g.create_group("summary"), summary)
    g.attrs["end_reason"] = tr.end_reason
    g.attrs["reference_altitude_m"] = float(reference_altitude_m)
    g.attrs["beta_max_rad"] = float(beta_max_rad)


def provenance(scenario_text: str, sc, vehicle_text: str, nu_trim: float, vehicle=None) -> dict:
    """File attributes that make a run reproducible: versions, scenario and vehicle text, seeds."""
    import piqp

    from ..core.numerics import platform as numerics_platform
    from ..loop.system import SEED_STREAMS
    from ..vehicle.params import as_dict

    return {
        "auvsim_version": __version__,
        "schema_version": SCHEMA_VERSION,
        "scenario_yaml": scenario_text,
        "scenario_name": sc.name,
        "seed": int(sc.seed),
        "seed_streams": "numpy.random.SeedSequence(seed).spawn(%d): %s" % (len(SEED_STREAMS), ", ".join(SEED_STREAMS)),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "vehicle_yaml": vehicle_text,
        "piqp_version": piqp.__version__,
        "numerics_platform": numerics_platform(),
        "nu_trim_revps": float(nu_trim),
        "vehicle_length_scale": float(sc.vehicle_ref.length_scale),
        **({} if vehicle is None else {"vehicle_params_json": json.dumps(as_dict(vehicle))}),
    }


TEMP_SUFFIXES = (".journal", ".unreadable", ".lock")  # names auvsim derives from an output name


def _name_max(folder: Path) -> int:
    """The longest file name the file system of ``folder`` (or its nearest existing parent) allows."""
    p = folder
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return os.pathconf(p, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


def _same_file(a: Path, b) -> bool:
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def check_output_path(path: Path, force: bool, inputs=()) -> None:
    """Refuse an existing file without ``force``; refuse what is not a regular file (a device, a
    FIFO, a symbolic link, a folder), one of the ``inputs``, or a name too long for the file
    system once auvsim's temporary prefix and suffixes are added; create missing directories;
    check writability. Raises ``OutputError``."""
    import stat

    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):  # NotADirectory: the folder step reports it
        st = None
    except (OSError, ValueError) as exc:
        raise OutputError(f"{path}: not a usable output name ({getattr(exc, 'strerror', None) or exc})") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{path}: is a directory")
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise OutputError(f"{path}: exists and is not a regular file (a device, FIFO or link); auvsim only "
                          "replaces regular files")
    if st is not None and not force:
        raise OutputError(f"{path}: already exists; use --force to overwrite")
    for inp in inputs:
        if inp is not None and _same_file(path, inp):
            raise OutputError(f"{path}: is an input of this command ({inp}); choose another output")
    longest = max(len(os.fsencode(f".{path.name}.tmp-{os.getpid()}")),
                  *(len(os.fsencode(path.name + sfx)) for sfx in TEMP_SUFFIXES))
    if longest > _name_max(path.parent):
        raise OutputError(f"{path}: the name is too long for its file system ({len(os.fsencode(path.name))} bytes; "
                          f"auvsim adds up to {longest - len(os.fsencode(path.name))} for its temporary names, "
                          f"the limit is {_name_max(path.parent)})")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{path.parent}: cannot create directory ({exc.strerror or exc})") from None
    if not os.access(path.parent, os.W_OK):
        raise OutputError(f"{path.parent}: directory is not writable")


def write_run_file(path: Path, tr, summary: dict, attrs: dict, reference_altitude_m: float,
                   beta_max_rad: float) -> None:
    """Write a run to a temporary file beside ``path`` and rename it when complete."""
    from . import h5io

    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with h5io.writing(tmp) as f:
            f.attrs["kind"] = "run"
            for k, v in attrs.items():
                f.attrs[k] = v
            write_run_group(f, tr, summary, reference_altitude_m, beta_max_rad)
        interrupt.check()  # Ctrl-C during the write: the temporary file goes, nothing is renamed
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write results ({exc.strerror or exc})") from None
    finally:
        if tmp.exists():
            tmp.unlink()


def _attr(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v


def read_summary(g) -> dict:
    """The summary attributes of a run group as Python values."""
    return {k: _attr(v) for k, v in g["summary"].attrs.items()}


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
            raise ResultsError(f"{path}: holds an external link to another file ({ext[0]}); "
                               "auvsim does not follow them")
        if int(ver) > SCHEMA_VERSION:
            raise ResultsError(f"{path}: written with results schema {int(ver)}, newer than this auvsim reads "
                               f"({SCHEMA_VERSION}); upgrade auvsim")
    except ResultsError:
        f.close()
        raise
    except READ_ERRORS:
        f.close()
        raise ResultsError(f"{path}: damaged HDF5 file (its attributes cannot be read)") from None
    return f
