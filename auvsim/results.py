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
=========================  ==========  ==================================================

Attributes of the run group: ``end_reason``; ``reference_altitude_m`` (the reference
altitude above the floor, m) and ``beta_max_rad`` (the rudder bound), which files written
by auvsim 0.1.0 lack (readers fall back: see :mod:`auvsim.report.read`).

File attributes: ``auvsim_version``, ``schema_version``, ``kind`` ("run"),
``scenario_yaml``, ``scenario_name``, ``seed``, ``seed_streams``, ``created``,
``vehicle_yaml``, ``piqp_version``, ``nu_trim_revps``, ``vehicle_length_scale`` and
``vehicle_params_json`` (the parameters actually simulated, after scaling).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from pathlib import Path

import numpy as np

from . import __version__, interrupt
from .sensors import SENSOR_UNITS
from .vehicle.state import IK, STATE_NAMES, STATE_UNITS

SCHEMA_VERSION = 1


class ResultsError(Exception):
    """A results file that cannot be read as an auvsim file (bad input, exit code 2)."""


class OutputError(Exception):
    """An output path that cannot be written (bad input, exit code 2)."""


def _ds(group, name, data, units, **attrs):
    d = group.create_dataset(name, data=data)
    d.attrs["units"] = units
    for k, v in attrs.items():
        d.attrs[k] = v
    return d


def write_run_group(g, tr, summary: dict, reference_altitude_m: float, beta_max_rad: float) -> None:
    """Write the datasets of one run into the h5py group ``g``, and as attributes of ``g`` what a
    reader needs besides them: the end reason, the reference altitude and the rudder bound."""
    from .mpc.base import STATUS_NAMES

    cols = ",".join(STATE_NAMES)
    units = ",".join(STATE_UNITS)
    alt = tr.state[:, IK] + reference_altitude_m
    _ds(g, "time_s", tr.time_s, "s")
    _ds(g, "plant/state", tr.state, units, columns=cols)
    _ds(g, "plant/altitude_m", alt, "m")
    _ds(g, "plant/position_m", tr.position_m, "m", columns="x,z", note="earth frame, x along track, z up")
    _ds(g, "plant/floor_angle_rad", tr.floor_angle_rad, "rad")
    _ds(g, "seafloor/height_m", tr.position_m[:, 1] - alt, "m", note="earth frame, up, under the vehicle")
    _ds(g, "measurement/y", tr.measurement, ",".join(SENSOR_UNITS[n] for n in tr.sensor_names),
        columns=",".join(tr.sensor_names), note="altitude reported as altitude minus reference")
    _ds(g, "estimate/state", tr.estimate, units, columns=cols)
    _ds(g, "estimate/covariance_diag", tr.covariance_diag, ",".join(f"({u})^2" for u in STATE_UNITS), columns=cols)
    from .estimation.flags import ESTIMATOR_FLAGS

    _ds(g, "estimate/flags", tr.est_flags, "1", codes=json.dumps({str(k): v for k, v in ESTIMATOR_FLAGS.items()}),
        note="bit field per step")
    _ds(g, "estimate/nees", tr.nees, "1", long_name="normalised estimation error squared against the true state")
    _ds(g, "estimate/nis", tr.nis, "1", long_name="normalised innovation squared of the step's update")
    _ds(g, "control/beta_rad", tr.beta_rad, "rad")
    _ds(g, "control/input_weight", tr.input_weight, "m^2/rad^2")
    _ds(g, "solver/status", tr.status, "1", codes=json.dumps(STATUS_NAMES))
    _ds(g, "solver/iterations", tr.iterations, "1")
    _ds(g, "solver/solve_time_s", tr.solve_time_s, "s")
    _ds(g, "solver/slack", tr.slack, "rad,m", columns="pitch,altitude")
    _ds(g, "step_time_s", tr.step_time_s, "s")
    sg = g.create_group("summary")
    for k, v in summary.items():
        sg.attrs[k] = v
    g.attrs["end_reason"] = tr.end_reason
    g.attrs["reference_altitude_m"] = float(reference_altitude_m)
    g.attrs["beta_max_rad"] = float(beta_max_rad)


def provenance(scenario_text: str, sc, vehicle_text: str, nu_trim: float, vehicle=None) -> dict:
    """File attributes that make a run reproducible: versions, scenario and vehicle text, seeds."""
    import piqp

    from .system import SEED_STREAMS
    from .vehicle.params import as_dict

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
    import h5py

    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with h5py.File(tmp, "w") as f:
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


_PROBE = """
import sys, h5py
def visit(name, obj):
    for v in obj.attrs.values():
        pass
    if isinstance(obj, h5py.Dataset):
        obj[()]
with h5py.File(sys.argv[1], "r") as f:
    for v in f.attrs.values():
        pass
    ext = []
    f.id.links.visit(lambda n: ext.append(n) if f.id.links.get_info(n).type == h5py.h5l.TYPE_EXTERNAL else None)
    if ext:
        sys.exit(3)
    f.visititems(visit)
"""


def probe_hdf5(path: Path, timeout_s: float = 60.0) -> None:
    """Read every object of an untrusted HDF5 file in a child process first: damaged metadata
    can crash or hang the HDF5 library itself, which no exception handler in this process
    would survive. Raises ResultsError when the child dies or does not finish."""
    import subprocess
    import sys

    try:
        res = subprocess.run([sys.executable, "-c", _PROBE, str(path)], capture_output=True, timeout=timeout_s,
                             stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        raise ResultsError(f"{path}: reading it does not finish (damaged HDF5 metadata)") from None
    if res.returncode == 3:
        raise ResultsError(f"{path}: holds an external link to another file; auvsim does not follow them")
    if res.returncode < 0:
        raise ResultsError(f"{path}: the HDF5 library crashed reading it (damaged file, signal {-res.returncode})")


def external_links(f) -> list[str]:
    """The names of every external link in the open HDF5 file ``f`` (none is followed)."""
    import h5py

    found: list[str] = []
    f.id.links.visit(lambda n: found.append(n.decode("utf-8", "replace"))
                     if f.id.links.get_info(n).type == h5py.h5l.TYPE_EXTERNAL else None)
    return found


def open_results(path: str | Path, probe: bool = False):
    """Open an auvsim results file read-only, checking that it is one and of a known schema.
    ``probe``: first read it whole in a child process (see :func:`probe_hdf5`)."""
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
        if external_links(f):
            raise ResultsError(f"{path}: holds an external link to another file ({external_links(f)[0]}); "
                               "auvsim does not follow them")
        if int(ver) > SCHEMA_VERSION:
            raise ResultsError(f"{path}: written with results schema {int(ver)}, newer than this auvsim reads "
                               f"({SCHEMA_VERSION}); upgrade auvsim")
    except ResultsError:
        f.close()
        raise
    except (OSError, RuntimeError, ValueError, TypeError, KeyError):
        f.close()
        raise ResultsError(f"{path}: damaged HDF5 file (its attributes cannot be read)") from None
    return f
