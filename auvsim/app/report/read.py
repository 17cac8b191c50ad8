"""Reading run and sweep files for the report, with checks: runs into :class:`RunData`,
sweeps into their state (:func:`auvsim.app.sweep.load_sweep_state`).

A run group carries its reference altitude and rudder bound as attributes; files written by
auvsim 0.1.0 lack them, and for those the report estimates the reference altitude from the
data and reads the bound from the stored scenario text, as 0.1.0 did.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...results.runfile import ResultsError, read_summary


@dataclass
class RunData:
    """One run file as the report draws it: its label, path, file attributes, summary and datasets,
    the reference altitude (m) and the rudder bound (rad)."""

    label: str
    path: str
    attrs: dict
    summary: dict
    d: dict  # dataset name -> array
    ref_alt: float
    beta_max_rad: float


RUN_DATASETS = (
    "time_s",
    "plant/state",
    "plant/altitude_m",
    "plant/position_m",
    "seafloor/height_m",
    "estimate/state",
    "estimate/covariance_diag",
    "control/beta_rad",
    "control/input_weight",
    "solver/status",
    "solver/solve_time_s",
    "step_time_s",
)


# the columns of each 2-D dataset; "state" is the run's state count: the paper's six, or the length of the
# file's state_var labels (a vehicle model with further states: the paper's six lead, auvsim.vehicle.composed)
RUN_WIDTH = {
    "plant/state": "state",
    "plant/position_m": 2,
    "estimate/state": "state",
    "estimate/covariance_diag": "state",
}
PAPER_STATES = 6
MAX_STATES = 64  # more state columns than any vehicle model would have: a damaged label dataset


def _state_width(g, path: str) -> int:
    """The run's number of state columns: its ``state_var`` labels' length (6 for files without them)."""
    import h5py

    labels = g.get("state_var")
    if not isinstance(labels, h5py.Dataset):
        return PAPER_STATES
    if labels.ndim != 1 or not PAPER_STATES <= labels.shape[0] <= MAX_STATES:
        raise ResultsError(
            f"{path}: dataset state_var has shape {labels.shape}, expected {PAPER_STATES} to {MAX_STATES} state labels"
        )
    return int(labels.shape[0])


def read_run_group(g, path: str) -> dict:
    """The datasets the report draws, from the run group ``g``, checked for presence, shape and type."""
    import h5py

    missing = [n for n in RUN_DATASETS if not isinstance(g.get(n), h5py.Dataset)]
    if missing:
        raise ResultsError(f"{path}: run data incomplete (missing {', '.join(missing)}); the file may be truncated")
    from ...results.probe import MAX_DATASET_BYTES

    for name in RUN_DATASETS:
        ds = g[name]
        size = math.prod(ds.shape or ()) * ds.dtype.itemsize
        if size > MAX_DATASET_BYTES:
            raise ResultsError(
                f"{path}: too large to report: dataset {name} of shape {ds.shape} ({size} bytes; "
                f"at most {MAX_DATASET_BYTES})"
            )
    d = {n: np.asarray(g[n][()]) for n in RUN_DATASETS}
    n = d["time_s"].shape[0] if d["time_s"].ndim == 1 else -1
    nx = _state_width(g, path)
    for name, a in d.items():
        w = RUN_WIDTH.get(name)
        want = (n, nx if w == "state" else w) if w is not None else (n,)
        if n < 1 or a.shape != want or a.dtype.kind not in "fiu":
            raise ResultsError(f"{path}: dataset {name} has shape {a.shape} ({a.dtype}), expected {want} numbers")
    fan = g.get("prediction/state")  # output.predictions (optional): drawn when its shape fits
    if (
        isinstance(fan, h5py.Dataset)
        and fan.ndim == 3
        and fan.dtype.kind == "f"
        and math.prod(fan.shape) * fan.dtype.itemsize <= MAX_DATASET_BYTES
    ):
        d["prediction/state"] = np.asarray(fan[()])
    return d


def _number_attr(g, name: str, path: str, positive: bool = False) -> float | None:
    """The attribute ``name`` of ``g`` as a float, ``None`` when absent; a value that is not a
    finite number (> 0 with ``positive``) is a damaged file."""
    if name not in g.attrs:
        return None
    v = g.attrs[name]
    v = v.item() if isinstance(v, np.generic) else v
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
        raise ResultsError(f"{path}: attribute {name} is {v!r}, expected a finite number{' > 0' if positive else ''}")
    return float(v)


def reference_altitude(g, d: dict, path: str) -> float:
    """The reference altitude (m) of the run group ``g``: its attribute ``reference_altitude_m``;
    for a file of auvsim 0.1.0 without it, the median of altitude - kappa over the datasets ``d``."""
    ref = _number_attr(g, "reference_altitude_m", path)
    if ref is not None:
        return ref
    alt = d["plant/altitude_m"] - d["plant/state"][:, 4]
    return float(np.nanmedian(alt)) if np.isfinite(alt).any() else 0.0


def beta_max(g, file_attrs: dict, path: str) -> float:
    """The rudder bound (rad) of the run group ``g``: its attribute ``beta_max_rad``; for a file of
    auvsim 0.1.0 without it, ``controller.beta_max_rad`` of the scenario text in the file attribute
    ``scenario_yaml`` (0.5, the scenario default, when it is not there or cannot be read)."""
    import yaml

    from ...core import yamlsafe

    bmax = _number_attr(g, "beta_max_rad", path, positive=True)
    if bmax is not None:
        return bmax
    try:
        return float(yamlsafe.load(file_attrs["scenario_yaml"])["controller"].get("beta_max_rad", 0.5))
    except (KeyError, TypeError, AttributeError, ValueError, yaml.YAMLError):
        return 0.5


def read_file(p: Path, f, runs: list, sweeps: list, mode: str = "full") -> None:
    """Read one open results file into ``runs`` or ``sweeps`` (raises on anything malformed).
    ``mode`` is the probe's (:func:`auvsim.results.probe.probe_hdf5`): a sweep's per-case groups are
    opened only after the probe checked them (mode ``"cases"``; else its facts say
    ``read_groups`` false)."""
    import h5py

    from ..sweep import load_sweep_state

    kind = f.attrs.get("kind")
    if isinstance(kind, bytes):
        kind = kind.decode("utf-8", "replace")
    if kind == "run":
        attrs = {k: f.attrs[k] for k in f.attrs}
        base_label = label = str(attrs.get("scenario_name", p.stem))
        n = 2
        while any(r.label == label for r in runs):
            label = f"{base_label} ({p.name})" if n == 2 else f"{base_label} ({p.name}, {n - 1})"
            n += 1
        if not isinstance(f.get("summary"), h5py.Group):
            raise ResultsError(f"{p}: run file without a summary; the file may be truncated")
        summary = read_summary(f)
        d = read_run_group(f, str(p))
        runs.append(
            RunData(label, str(p), attrs, summary, d, reference_altitude(f, d, str(p)), beta_max(f, attrs, str(p)))
        )
    elif kind == "sweep":
        if not isinstance(f.get("cases_data"), h5py.Group) or not isinstance(f.get("cases"), h5py.Dataset):
            raise ResultsError(f"{p}: sweep file without its cases; the file may be truncated")
        from .bounds import check_sweep

        check_sweep(f, str(p))
        state, facts = load_sweep_state(f, str(p))
        facts["summary_only"] = bool(f.attrs.get("summary_only", False))
        facts["read_groups"] = mode == "cases" and not facts["summary_only"]
        sweeps.append((p, f, state, facts))
    else:
        raise ResultsError(f"{p}: unknown kind {kind!r} (expected 'run' or 'sweep')")
