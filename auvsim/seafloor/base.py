"""What every sea-floor model supplies, and the compiled evaluation of height profiles.

A floor is the disturbance of eqs. (13)-(16): it supplies the floor term
``f = C_f x_f`` of eq. (16), i.e. minus the angular rate of the floor under the
vehicle, ``theta*_dot = -f``. Two kinds exist:

* *state-driven* floors: ``x_f`` obeys eq. (13) (``tau_s``, ``sigma_radps``;
  with ``sigma_radps = 0`` and ``tau_s = inf`` the floor keeps its slope);
* *profile* floors: a height ``H(X)`` along track. The floor angle is
  ``theta* = atan(H'(X))`` and ``f = -H''(X) X_dot / (1 + H'(X)^2)``; ``x_f``
  then carries that value instead of obeying eq. (13).

A profile floor gives its shape to the compiled plant as a *profile vector*:
a sum of sinusoids and a piecewise cubic (either may be empty), evaluated by
:func:`profile_slopes` and :func:`profile_height`. numba cannot cache a kernel
that takes a function as an argument (measured: every process recompiles it,
and each call costs 12-18 us of dispatch), so floors compile to this common
form rather than to a kernel of their own; the Python methods below evaluate
the same vector with the same code, so the maths of a floor exists once.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.jit import kernel

NO_PROFILE = np.zeros(2)  # no sinusoids, no cubic pieces: a state-driven floor


class SeaFloor:
    """Base of every floor model: a state-driven floor unless :meth:`profile` is non-empty.

    Subclasses set ``tau_s`` / ``sigma_radps`` (eq. 13) or return a profile vector
    (see :func:`pack_profile`), and may change the EKF's defaults for ``x_f``."""

    tau_s: float = math.inf
    sigma_radps: float = 0.0
    driven_by_noise: bool = False

    def profile(self) -> np.ndarray:
        """The profile vector for the compiled plant (:data:`NO_PROFILE`: state-driven)."""
        return NO_PROFILE

    @property
    def is_profile(self) -> bool:
        """True if ``x_f`` is given by a height profile rather than by eq. (13)."""
        return self.profile() is not NO_PROFILE

    def f_of_position(self, X: float, Xdot: float) -> float | None:
        """``f`` of a profile floor at along-track position ``X`` [m] moving at ``Xdot`` [m/s];
        ``None`` for state-driven floors."""
        if not self.is_profile:
            return None
        return floor_term(self.profile(), X, Xdot)

    def slope0(self) -> float:
        """Floor angle theta* [rad] at X = 0."""
        return math.atan(profile_slopes(self.profile(), 0.0)[0]) if self.is_profile else 0.0

    def height0(self) -> float:
        """Floor height [m] at X = 0 (earth frame, up)."""
        return profile_height(self.profile(), 0.0) if self.is_profile else 0.0

    def process_std_xf(self, dt_s: float) -> float:
        """Default EKF process noise of ``x_f`` per control step [rad/s]."""
        return 1e-6

    def initial_std_xf(self) -> float:
        """Default EKF initial std of ``x_f`` [rad/s]."""
        return 1e-3


def pack_profile(harmonics=(), spline=None) -> np.ndarray:
    """A profile vector: ``harmonics`` as (amplitude_m, wavenumber_radpm) pairs, and
    ``spline`` a ``scipy.interpolate.PPoly`` of order 4 (a cubic; linear beyond its ends).
    Layout: ``[n_h, a_1, k_1, .., n_s, x_0..x_ns, c3.., c2.., c1.., c0..]``."""
    parts = [[float(len(harmonics))]]
    for a, k in harmonics:
        parts.append([float(a), float(k)])
    if spline is None:
        parts.append([0.0])
    else:
        c = spline.c
        parts.append([float(c.shape[1])])
        parts += [spline.x, c[0], c[1], c[2], c[3]]
    return np.concatenate([np.asarray(p, dtype=float) for p in parts])


@kernel
def spline_d12(sp, X):
    """First and second derivative of the piecewise cubic packed in ``sp``
    (``[n, x_0..x_n, c3_0..c3_{n-1}, c2.., c1.., c0..]``); linear beyond the ends."""
    n = int(sp[0])
    x0 = sp[1]
    xn = sp[1 + n]
    c3 = 2 + n
    c2 = c3 + n
    c1 = c2 + n
    if x0 >= X:
        return sp[c1], 0.0
    if xn <= X:
        i = n - 1
        d = xn - sp[1 + i]
        return 3.0 * sp[c3 + i] * d * d + 2.0 * sp[c2 + i] * d + sp[c1 + i], 0.0
    lo = 0
    hi = n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if sp[1 + mid] <= X:
            lo = mid
        else:
            hi = mid
    d = X - sp[1 + lo]
    return (3.0 * sp[c3 + lo] * d * d + 2.0 * sp[c2 + lo] * d + sp[c1 + lo], 6.0 * sp[c3 + lo] * d + 2.0 * sp[c2 + lo])


@kernel
def profile_slopes(fp, X):
    """``(H'(X), H''(X))`` of the profile vector ``fp`` (see :func:`pack_profile`)."""
    nh = int(fp[0])
    h1 = 0.0
    h2 = 0.0
    for i in range(nh):
        a = fp[1 + 2 * i]
        kw = fp[2 + 2 * i]
        t1 = a * kw * math.cos(kw * X)
        t2 = -a * kw * kw * math.sin(kw * X)
        if i == 0:
            h1 = t1
            h2 = t2
        else:
            h1 += t1
            h2 += t2
    s = 1 + 2 * nh
    if fp[s] > 0.0:
        t1, t2 = spline_d12(fp[s:], X)
        if nh == 0:
            h1 = t1
            h2 = t2
        else:
            h1 += t1
            h2 += t2
    return h1, h2


@kernel
def floor_term(fp, X, Xdot):
    """``f = -theta*_dot = -H''(X) X_dot / (1 + H'(X)^2)`` of a profile floor (eq. 16)."""
    h1, h2 = profile_slopes(fp, X)
    return -h2 * Xdot / (1.0 + h1 * h1)


@kernel
def profile_height(fp, X):
    """``H(X)`` [m] of the profile vector ``fp``."""
    nh = int(fp[0])
    h = 0.0
    for i in range(nh):
        h += fp[1 + 2 * i] * math.sin(fp[2 + 2 * i] * X)
    s = 1 + 2 * nh
    n = int(fp[s])
    if n > 0:
        xs = s + 1
        c3 = xs + n + 1
        c2, c1, c0 = c3 + n, c3 + 2 * n, c3 + 3 * n
        x0, xn = fp[xs], fp[xs + n]
        e = min(max(X, x0), xn)
        lo = 0
        for i in range(n):
            if fp[xs + i] <= e:
                lo = i
        d = e - fp[xs + lo]
        he = ((fp[c3 + lo] * d + fp[c2 + lo]) * d + fp[c1 + lo]) * d + fp[c0 + lo]
        h += he + spline_d12(fp[s:], e)[0] * (X - e)
    return h
