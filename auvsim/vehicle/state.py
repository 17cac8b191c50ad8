"""The state vector of the paper, ``x = (u, w, q, theta, kappa, x_f)`` (SI units).

====  =========  ======  ==========================================================
idx   name       unit    meaning
====  =========  ======  ==========================================================
0     u          m/s     surge speed (body x, forward)
1     w          m/s     heave speed (body z, down)
2     q          rad/s   pitch rate, positive nose up
3     theta      rad     pitch relative to the sea floor (eq. 15), positive nose up
4     kappa      m       altitude above the floor minus the reference altitude
5     x_f        rad/s   sea-floor filter state; the floor's angular rate is -C_f x_f
====  =========  ======  ==========================================================

``kappa`` is the tracking error: eq. (17) holds for it unchanged because the
reference altitude is constant. Every other module names states by these
indices, never by literals.
"""

STATE_NAMES = ("u", "w", "q", "theta", "kappa", "x_f")
STATE_UNITS = ("m/s", "m/s", "rad/s", "rad", "m", "rad/s")
NX = 6
IU, IW, IQ, ITH, IK, IXF = range(NX)
