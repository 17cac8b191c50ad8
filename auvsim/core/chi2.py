"""Chi-square quantiles without importing ``scipy.stats`` (0.6 s of a run's start-up here), and
remembered across processes so that a run needs no ``scipy.special`` either.

``scipy.stats.chi2.ppf(q, df)`` is ``2 * scipy.special.gammaincinv(df / 2, q)`` (its ``_ppf``,
times scale 1 plus loc 0): the same numbers, bit for bit (checked in tests/test_ekf.py).

Every run asks for the same few quantiles (the EKF's gate, the 95 % bands of its NEES), and
``import scipy.special`` was 0.14 s of the 1.0-1.4 s of CPU an ``auvsim run`` or a sweep worker
takes to start once its kernels load without numba's refresh (2-core AMD EPYC). So each answer is
kept in auvsim's cache (``cache_path("quantiles")``), one JSON record per question: the quantiles
as ``float.hex`` (the bits SciPy returned, so no result moves), keyed by the sha256 of the
probabilities, the degrees of freedom and SciPy's version. A record carries a sha256 digest beside
it (:mod:`auvsim.core.kernelcache`): a damaged, foreign or truncated one is removed with one line on
stderr and the quantiles computed again; a cache that cannot be written only costs the import.
"""

from __future__ import annotations

import contextlib
import hashlib

import numpy as np

FORMAT = "auvsim chi-square quantiles 1"
AGAIN = "the quantiles are computed again"


_KNOWN: dict = {}  # (shape, the probabilities' bytes, dof) -> the quantiles, this process's answers


def chi2_ppf(q, df):
    """The ``q`` quantile(s) of the chi-square distribution with ``df`` degrees of freedom: a
    NumPy float for a number ``q``, an array of ``q``'s shape for a sequence. Asked again in the
    same process (a sweep worker's every case), the answer is this process's, not the record's."""
    qs = np.asarray(q, dtype=float)
    asked = (qs.shape, qs.tobytes(), float(df))
    got = _KNOWN.get(asked)
    if got is None:
        got = _KNOWN[asked] = _quantiles(qs, df)
    return got.copy() if isinstance(got, np.ndarray) else got


def _quantiles(qs: np.ndarray, df):
    """The record's quantiles, or SciPy's (then recorded)."""
    path = _record_path(qs, df)
    got = None if path is None else _recalled(path, qs.shape)
    if got is not None:
        return got
    from scipy.special import gammaincinv

    out = 2.0 * gammaincinv(0.5 * df, qs)
    if path is not None:
        with contextlib.suppress(OSError):
            _remember(path, np.asarray(out, dtype=float))
    return out


def record_key(qs: np.ndarray, df) -> str:
    """The key of the record of ``chi2_ppf(qs, df)`` (the module docstring)."""
    import scipy  # the package alone: numba has imported it already

    h = hashlib.sha256()
    h.update(FORMAT.encode())
    h.update(repr((qs.shape, [float(v).hex() for v in qs.ravel()], float(df).hex())).encode())
    h.update(scipy.__version__.encode())
    return h.hexdigest()[:32]


def _record_path(qs: np.ndarray, df):
    from .cachedir import cache_path

    try:
        return cache_path("quantiles") / f"{record_key(qs, df)}.json"
    except (OSError, ImportError):  # no cache can be made, or no SciPy (which then fails as before)
        return None


def _recalled(path, shape):
    from .kernelcache import recalled_record

    def decode(rec):
        values = np.array([float.fromhex(v) for v in rec["quantiles"]], dtype=float)
        return values.reshape(shape)[()]  # a 0-d answer as a NumPy float, as SciPy gives it

    return recalled_record(path, FORMAT, decode, what=AGAIN, reason="it is not a quantile record of this key")


def _remember(path, out: np.ndarray) -> None:
    from .kernelcache import remember_record

    remember_record(path, FORMAT, quantiles=[float(v).hex() for v in out.ravel()])
