"""The trim's result, remembered across processes: a model's ``trim`` (the REMUS 100's propeller
speed, a root found by SciPy's ``brentq``) is computed once per model, parameters and cruise speed
and kept in auvsim's cache (``cache_path("trims")``), so that a run, and every worker of a sweep,
reads the value instead of solving again. What this saves is not the root (a few milliseconds) but
``import scipy.optimize``: 0.4-0.7 s on its own on the 2-core machine, about 0.13 s of a run's start
once what numba imports of SciPy anyway is counted (a run of a few steps: 1.83 -> 1.70 s). The value
read is the bits the trim returned (``float.hex``), so results do not move.

A record is kept only for a trim that returns the parameters with top-level float fields changed
(a dataclass, as ``dataclasses.replace(p, nu=...)``); any other trim runs every time. The key is
the sha256 of everything the value depends on: auvsim's kernel sources (the stamp of
:mod:`auvsim.core.jit`), the model's generated code (its module name holds the generator's key:
the model's source, the generator's, numba's, CasADi's and Python's versions),
the trim's source file, the parameters' float leaves and structure, the cruise speed, SciPy's
version. A record is a JSON file with its sha256 digest beside it (:mod:`auvsim.core.kernelcache`):
a damaged, foreign or truncated record is removed with one line on stderr and the trim computed
again; a cache that cannot be written (read-only, full) only costs the solve.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import inspect
from pathlib import Path

import numpy as np

from ..core.jit import _package_stamp as package_stamp
from .paramtree import parameter_leaves

FORMAT = "auvsim trim record 1"


def _scipy_version() -> str:
    try:
        import scipy  # the package alone: cheap, unlike scipy.optimize
    except ImportError:
        return "none"
    return scipy.__version__


def _source_of(fn) -> bytes:
    try:
        src = inspect.getsourcefile(fn)
        return Path(src).read_bytes() if src else fn.__qualname__.encode()
    except (TypeError, OSError):
        return repr(fn).encode()


def record_key(model, params, cruise_speed_mps: float, generated: str) -> str:
    """The record's key (see the module docstring); ``generated``: the name of the model's
    generated module."""
    floats, structure = parameter_leaves(params)
    h = hashlib.sha256()
    h.update(FORMAT.encode())
    h.update(package_stamp().encode())  # auvsim's kernel sources: the surge rate the trim solves runs them
    h.update(generated.encode())
    h.update(_source_of(model.trim))
    h.update(repr(structure).encode())
    h.update(repr([(p, float(v).hex()) for p, v in floats]).encode())
    h.update(float(cruise_speed_mps).hex().encode())
    h.update(_scipy_version().encode())
    return h.hexdigest()[:32]


def remembered(model, params, cruise_speed_mps: float, generated: str, solve):
    """``solve()`` (the model's trim of ``params``), or the parameters it returned before, from the
    record of :func:`record_key`."""
    if not dataclasses.is_dataclass(params) or isinstance(params, type):
        return solve()
    from ..core.cachedir import cache_path
    from ..core.kernelcache import recalled_record

    key = record_key(model, params, cruise_speed_mps, generated)
    try:
        path = cache_path("trims") / f"{key}.json"
    except OSError:  # no cache can be made: solve
        return solve()
    got = recalled_record(
        path,
        FORMAT,
        lambda rec: dataclasses.replace(params, **{n: float.fromhex(v) for n, v in rec["fields"].items()}),
        what="the trim is computed again",
        reason="it is not a trim record of this key",
    )
    if got is not None:
        return got
    out = solve()
    changed = _changed_floats(params, out)
    if changed is not None:
        from ..core.kernelcache import remember_record

        with contextlib.suppress(OSError):
            remember_record(path, FORMAT, fields={n: float(v).hex() for n, v in changed.items()})
    return out


def _changed_floats(before, after) -> dict | None:
    """The top-level float fields ``after`` changed from ``before``, if that is all it changed
    (else None: nothing is recorded). Fields the dataclass derives (``init=False``, remade by
    ``dataclasses.replace``) are not compared."""
    if type(after) is not type(before):
        return None
    changed = {}
    for f in dataclasses.fields(before):
        if not f.init:
            continue
        a, b = getattr(before, f.name), getattr(after, f.name)
        if isinstance(a, float) and isinstance(b, float):
            if a.hex() != b.hex():
                changed[f.name] = b
        elif a is not b and not _same(a, b):
            return None
    return changed


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (
            isinstance(a, np.ndarray)
            and isinstance(b, np.ndarray)
            and a.dtype == b.dtype
            and a.tobytes() == b.tobytes()
        )
    try:
        return type(a) is type(b) and bool(a == b)
    except (TypeError, ValueError):
        return False
