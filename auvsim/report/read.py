"""Reading run and sweep files for the report, with checks: runs into :class:`RunData`,
sweeps into their state (:func:`auvsim.sweep.load_sweep_state`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..results import ResultsError, read_summary


@dataclass
class RunData:
    """One run file as the report draws it: its label, path, file attributes, summary and datasets."""
    label: str
    path: str
    attrs: dict
    summary: dict
    d: dict  # dataset name -> array
    ref_alt: float


RUN_DATASETS = ("time_s", "plant/state", "plant/altitude_m", "plant/position_m", "seafloor/height_m",
                "estimate/state", "estimate/covariance_diag", "control/beta_rad", "control/input_weight",
                "solver/status", "solver/solve_time_s", "step_time_s")


RUN_WIDTH = {"plant/state": 6, "plant/position_m": 2, "estimate/state": 6, "estimate/covariance_diag": 6}


def read_run_group(g, path: str) -> dict:
    """The datasets the report draws, from the run group ``g``, checked for presence, shape and type."""
    import h5py

    missing = [n for n in RUN_DATASETS if not isinstance(g.get(n), h5py.Dataset)]
    if missing:
        raise ResultsError(f"{path}: run data incomplete (missing {', '.join(missing)}); the file may be truncated")
    d = {n: np.asarray(g[n][()]) for n in RUN_DATASETS}
    n = d["time_s"].shape[0] if d["time_s"].ndim == 1 else -1
    for name, a in d.items():
        want = (n, RUN_WIDTH[name]) if name in RUN_WIDTH else (n,)
        if n < 1 or a.shape != want or a.dtype.kind not in "fiu":
            raise ResultsError(f"{path}: dataset {name} has shape {a.shape} ({a.dtype}), expected {want} numbers")
    return d


def read_file(p: Path, f, runs: list, sweeps: list) -> None:
    """Read one open results file into ``runs`` or ``sweeps`` (raises on anything malformed)."""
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
        alt = d["plant/altitude_m"] - d["plant/state"][:, 4]
        ref = float(np.nanmedian(alt)) if np.isfinite(alt).any() else 0.0
        runs.append(RunData(label, str(p), attrs, summary, d, ref))
    elif kind == "sweep":
        if not isinstance(f.get("cases_data"), h5py.Group) or not isinstance(f.get("cases"), h5py.Dataset):
            raise ResultsError(f"{p}: sweep file without its cases; the file may be truncated")
        state, facts = load_sweep_state(f, str(p))
        sweeps.append((p, f, state, facts))
    else:
        raise ResultsError(f"{p}: unknown kind {kind!r} (expected 'run' or 'sweep')")
