"""Chi-square quantiles without importing ``scipy.stats`` (0.6 s of a run's start-up here).

``scipy.stats.chi2.ppf(q, df)`` is ``2 * scipy.special.gammaincinv(df / 2, q)`` (its ``_ppf``,
times scale 1 plus loc 0): the same numbers, bit for bit (checked in tests/test_ekf.py).
"""

from __future__ import annotations

import numpy as np


def chi2_ppf(q, df):
    """The ``q`` quantile(s) of the chi-square distribution with ``df`` degrees of freedom."""
    from scipy.special import gammaincinv

    return 2.0 * gammaincinv(0.5 * df, np.asarray(q, dtype=float))
