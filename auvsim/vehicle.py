"""Vertical-plane vehicle model of the seed paper, eqs. (1)-(17), (19)-(21).

State vector (SI units), the paper's ``x = (u, w, q, theta, kappa, x_f)``:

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
reference altitude is constant.

Inputs: rudder (stern plane) angle ``beta`` [rad], positive trailing edge down;
propeller speed ``nu`` [rev/s], held at its trim value; sea-floor noise ``xi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

STATE_NAMES = ("u", "w", "q", "theta", "kappa", "x_f")
STATE_UNITS = ("m/s", "m/s", "rad/s", "rad", "m", "rad/s")
NX = 6
IU, IW, IQ, ITH, IK, IXF = range(6)


class VehicleError(ValueError):
    """A vehicle parameter file that cannot be used; ``problems`` lists each issue."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of eqs. (1)-(12), SI units; see ``auvsim/data/remus100.yaml``."""

    name: str
    rho: float  # kg/m^3
    m: float  # kg
    MI: np.ndarray  # (3, 3) inertia incl. added mass
    Dh: np.ndarray  # (3, 3) damping, multiplied by u
    bw: float  # m, rudder span
    cw: float  # m, rudder chord
    Czo: float  # 1/rad, lift slope
    Cxo: float  # profile drag coefficient
    daw: float  # m, signed x position of the rudder
    quadratic_lift_odd: bool
    Dp: float  # m, propeller diameter
    Ct: tuple[float, float, float, float]
    Cn: float
    Dap: float  # m, signed x position of the propeller
    MI_inv: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "MI_inv", np.linalg.inv(self.MI))

    @property
    def Sw(self) -> float:
        """Rudder surface b_w c_w [m^2] (eq. 9)."""
        return self.bw * self.cw


_VEHICLE_KEYS = {
    "name": str,
    "rho_kgpm3": float,
    "mass_kg": float,
    "inertia_MI": "3x3",
    "damping_Dh": "3x3",
    "rudder": {
        "span_bw_m": float,
        "chord_cw_m": float,
        "C_zow_per_rad": float,
        "C_xow": float,
        "d_aw_m": float,
        "quadratic_lift": ("odd", "literal"),
    },
    "propeller": {"diameter_Dp_m": float, "Ct": "4", "C_n": float, "D_ap_m": float},
}
_POSITIVE = {"rho_kgpm3", "mass_kg", "rudder.span_bw_m", "rudder.chord_cw_m", "propeller.diameter_Dp_m"}


def _check_tree(data, spec, prefix, problems, out):
    if not isinstance(data, dict):
        problems.append(f"{prefix or '<top>'}: expected a mapping, got {type(data).__name__}")
        return
    for key in data:
        if key not in spec:
            problems.append(f"{prefix}{key}: unknown key (expected one of {', '.join(spec)})")
    for key, kind in spec.items():
        path = f"{prefix}{key}"
        if key not in data:
            problems.append(f"{path}: missing")
            continue
        val = data[key]
        if isinstance(kind, dict):
            _check_tree(val, kind, path + ".", problems, out)
        elif kind is str:
            if not isinstance(val, str):
                problems.append(f"{path}: expected a string")
            out[path] = val
        elif kind is float:
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
                problems.append(f"{path}: expected a finite number, got {val!r}")
            elif path in _POSITIVE and val <= 0:
                problems.append(f"{path}: must be > 0, got {val!r}")
            out[path] = val
        elif isinstance(kind, tuple):
            if val not in kind:
                problems.append(f"{path}: expected one of {', '.join(kind)}, got {val!r}")
            out[path] = val
        else:
            shape = (3, 3) if kind == "3x3" else (4,)
            try:
                arr = np.array(val, dtype=float)
                ok = arr.shape == shape and np.all(np.isfinite(arr))
            except (TypeError, ValueError):
                ok = False
            if not ok:
                problems.append(f"{path}: expected {'a 3x3 matrix' if shape == (3, 3) else 'a list of 4 numbers'} of finite numbers")
            else:
                out[path] = arr


def vehicle_from_dict(data: dict, source: str = "<vehicle>") -> VehicleParams:
    """Validate a vehicle mapping (the layout of ``remus100.yaml``) and build the parameters."""
    problems: list[str] = []
    flat: dict = {}
    _check_tree(data, _VEHICLE_KEYS, "", problems, flat)
    if not problems:
        MI = flat["inertia_MI"]
        if not np.allclose(MI, MI.T) or np.any(np.linalg.eigvalsh(0.5 * (MI + MI.T)) <= 0):
            problems.append("inertia_MI: must be symmetric positive definite")
    if problems:
        raise VehicleError([f"{source}: {p}" for p in problems])
    return VehicleParams(
        name=flat["name"],
        rho=float(flat["rho_kgpm3"]),
        m=float(flat["mass_kg"]),
        MI=flat["inertia_MI"],
        Dh=flat["damping_Dh"],
        bw=float(flat["rudder.span_bw_m"]),
        cw=float(flat["rudder.chord_cw_m"]),
        Czo=float(flat["rudder.C_zow_per_rad"]),
        Cxo=float(flat["rudder.C_xow"]),
        daw=float(flat["rudder.d_aw_m"]),
        quadratic_lift_odd=flat["rudder.quadratic_lift"] == "odd",
        Dp=float(flat["propeller.diameter_Dp_m"]),
        Ct=tuple(float(c) for c in flat["propeller.Ct"]),
        Cn=float(flat["propeller.C_n"]),
        Dap=float(flat["propeller.D_ap_m"]),
    )


def default_vehicle_text() -> str:
    return resources.files("auvsim").joinpath("data/remus100.yaml").read_text()


def load_vehicle(spec: str, base_dir: Path | None = None) -> tuple[VehicleParams, str]:
    """Load ``"default"`` or a vehicle YAML path; return the parameters and the file text."""
    import yaml

    if spec == "default":
        text, source = default_vehicle_text(), "remus100.yaml (default)"
    else:
        path = Path(spec)
        if base_dir is not None and not path.is_absolute():
            path = base_dir / path
        try:
            text = path.read_bytes().decode("utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise VehicleError([f"{path}: cannot read vehicle file ({getattr(exc, 'strerror', None) or exc})"]) from None
        source = str(path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise VehicleError([f"{source}: invalid YAML{where}: {getattr(exc, 'problem', exc)}"]) from None
    return vehicle_from_dict(data, source), text


class Dynamics:
    """Continuous dynamics ``x_dot = f(x, beta, xi)`` (eq. 19) and analytic Jacobians.

    ``nu`` (propeller speed, rev/s) is fixed at construction; the floor term of
    eq. (16) is ``C_f x_f`` with ``C_f = 1`` and eq. (13) reads
    ``x_f_dot = -x_f / tau_f + sigma_f sqrt(2 / tau_f) xi`` (``tau_f = inf`` and
    ``sigma_f = 0`` give a floor that keeps its current slope rate).
    """

    def __init__(self, p: VehicleParams, nu: float, tau_f: float = 20.0, sigma_f: float = 0.0):
        self.p = p
        self.nu = float(nu)
        self.a_f = 0.0 if not math.isfinite(tau_f) else -1.0 / tau_f
        self.b_f = 0.0 if not math.isfinite(tau_f) else sigma_f * math.sqrt(2.0 / tau_f)
        mi = p.MI_inv
        self._mi = [[float(mi[i, j]) for j in range(3)] for i in range(3)]
        self._dh = [[float(p.Dh[i, j]) for j in range(3)] for i in range(3)]
        self._k0 = 0.5 * p.rho * p.Sw
        self._induced = p.cw * p.Czo**2 / (2.0 * math.pi * p.bw)
        n = self.nu
        self._thrust_k = p.rho * abs(n) * n * p.Dp**4
        self._normal_k = p.rho * abs(n) * p.Dp**3 * p.Cn
        self._jden = abs(n * p.Dp)

    # -- forces --------------------------------------------------------------------------
    def _rudder(self, u, w, beta, want_jac):
        """Rudder forces (eqs. 3-11) and, if asked, their partials wrt (u, w, beta)."""
        p = self.p
        V2 = u * u + w * w
        if V2 > 1e-12:
            V = math.sqrt(V2)
            s = max(-1.0, min(1.0, w / V))
            eps = math.asin(s)
            sgn = 1.0 if u >= 0 else -1.0
            deps_du = -w * sgn / V2
            deps_dw = abs(u) / V2
        else:
            eps = deps_du = deps_dw = 0.0
        a = eps + beta
        cx = -(p.Cxo + self._induced * a * a)
        dcx = -2.0 * self._induced * a
        if p.quadratic_lift_odd:
            cz = -(p.Czo * a + 2.1 * a * abs(a))
            dcz = -(p.Czo + 4.2 * abs(a))
        else:
            cz = -(p.Czo * a + 2.1 * a * a)
            dcz = -(p.Czo + 4.2 * a)
        k = self._k0 * V2
        sb, cb = math.sin(beta), math.cos(beta)
        lx = 0.2 * p.cw
        f1 = k * (cz * sb + cx * cb)
        f2 = k * (cz * cb - cx * sb)
        f3 = -f2 * (lx * cb + p.daw) - f1 * (lx * sb)
        if not want_jac:
            return f1, f2, f3, None
        # partials of the coefficient combinations wrt the incidence a
        g1 = cz * sb + cx * cb
        g2 = cz * cb - cx * sb
        dg1_da = dcz * sb + dcx * cb
        dg2_da = dcz * cb - dcx * sb
        dk_du = 2.0 * self._k0 * u
        dk_dw = 2.0 * self._k0 * w
        d1 = [dk_du * g1 + k * dg1_da * deps_du, dk_dw * g1 + k * dg1_da * deps_dw,
              k * (dg1_da + cz * cb - cx * sb)]
        d2 = [dk_du * g2 + k * dg2_da * deps_du, dk_dw * g2 + k * dg2_da * deps_dw,
              k * (dg2_da - cz * sb - cx * cb)]
        d3 = [-d2[i] * (lx * cb + p.daw) - d1[i] * (lx * sb) for i in range(3)]
        d3[2] += f2 * lx * sb - f1 * lx * cb
        return f1, f2, f3, (d1, d2, d3)

    def _propeller(self, u, w):
        """Propeller force and moment (eq. 12) and d/du of the thrust."""
        p = self.p
        if self._jden == 0.0:
            return 0.0, 0.0, 0.0, 0.0
        J = u / self._jden
        c0, c1, c2, c3 = p.Ct
        T = self._thrust_k * (c0 + J * (c1 + J * (c2 + J * c3)))
        dT_du = self._thrust_k * (c1 + J * (2.0 * c2 + 3.0 * c3 * J)) / self._jden
        Fz = -self._normal_k * w
        M = self._normal_k * p.Dap * w
        return T, Fz, M, dT_du

    # -- dynamics ----------------------------------------------------------------------
    def f(self, x, beta: float, xi: float = 0.0, out: np.ndarray | None = None) -> np.ndarray:
        """``x_dot`` of eq. (19) at state ``x`` (6,), rudder ``beta`` and floor noise ``xi``."""
        u, w, q, th, _kap, xf = (float(v) for v in x)
        r = self._rhs(u, w, q, beta, False)[0]
        mi = self._mi
        if out is None:
            out = np.empty(NX)
        out[0] = mi[0][0] * r[0] + mi[0][1] * r[1] + mi[0][2] * r[2]
        out[1] = mi[1][0] * r[0] + mi[1][1] * r[1] + mi[1][2] * r[2]
        out[2] = mi[2][0] * r[0] + mi[2][1] * r[1] + mi[2][2] * r[2]
        out[3] = q + xf
        out[4] = u * math.sin(th) - w * math.cos(th)
        out[5] = self.a_f * xf + self.b_f * xi
        return out

    def _rhs(self, u, w, q, beta, want_jac):
        p, dh = self.p, self._dh
        f1, f2, f3, dr = self._rudder(u, w, beta, want_jac)
        T, Fz, Mp, dT_du = self._propeller(u, w)
        r0 = -p.m * q * w + u * (dh[0][0] * u + dh[0][1] * w + dh[0][2] * q) + f1 + T
        r1 = p.m * q * u + u * (dh[1][0] * u + dh[1][1] * w + dh[1][2] * q) + f2 + Fz
        r2 = u * (dh[2][0] * u + dh[2][1] * w + dh[2][2] * q) + f3 + Mp
        if not want_jac:
            return (r0, r1, r2), None
        d1, d2, d3 = dr
        nk = self._normal_k
        # rows: d r_i / d (u, w, q, beta)
        jr = [
            [dh[0][0] * u + (dh[0][0] * u + dh[0][1] * w + dh[0][2] * q) + d1[0] + dT_du,
             -p.m * q + u * dh[0][1] + d1[1], -p.m * w + u * dh[0][2], d1[2]],
            [p.m * q + dh[1][0] * u + (dh[1][0] * u + dh[1][1] * w + dh[1][2] * q) + d2[0],
             u * dh[1][1] + d2[1] - nk, p.m * u + u * dh[1][2], d2[2]],
            [dh[2][0] * u + (dh[2][0] * u + dh[2][1] * w + dh[2][2] * q) + d3[0],
             u * dh[2][1] + d3[1] + nk * p.Dap, u * dh[2][2], d3[2]],
        ]
        return (r0, r1, r2), jr

    def jacobians(self, x, beta: float, A: np.ndarray | None = None, B: np.ndarray | None = None):
        """Continuous Jacobians ``A = df/dx`` (6, 6) and ``B = df/dbeta`` (6,) at ``xi = 0``."""
        u, w, q, th, _kap, _xf = (float(v) for v in x)
        _, jr = self._rhs(u, w, q, beta, True)
        mi = self._mi
        if A is None:
            A = np.zeros((NX, NX))
        else:
            A.fill(0.0)
        if B is None:
            B = np.zeros(NX)
        for i in range(3):
            for j in range(3):
                A[i, j] = mi[i][0] * jr[0][j] + mi[i][1] * jr[1][j] + mi[i][2] * jr[2][j]
            B[i] = mi[i][0] * jr[0][3] + mi[i][1] * jr[1][3] + mi[i][2] * jr[2][3]
        B[3] = B[4] = B[5] = 0.0
        A[3, IQ] = 1.0
        A[3, IXF] = 1.0
        st, ct = math.sin(th), math.cos(th)
        A[4, IU] = st
        A[4, IW] = -ct
        A[4, ITH] = u * ct + w * st
        A[5, IXF] = self.a_f
        return A, B

    # -- discrete internal model (eqs. 20-21) -------------------------------------------
    def euler_step(self, x, beta: float, h: float, out: np.ndarray | None = None) -> np.ndarray:
        """``x_{k+1} = x_k + h f(x_k, beta_k, 0)`` (eqs. 20-21)."""
        out = self.f(x, beta, 0.0, out)
        out *= h
        out += x
        return out

    def euler_jacobians(self, x, beta: float, h: float, A=None, B=None):
        """Jacobians of ``euler_step``: ``I + h df/dx`` and ``h df/dbeta``."""
        A, B = self.jacobians(x, beta, A, B)
        A *= h
        A[np.diag_indices(NX)] += 1.0
        B *= h
        return A, B


def trim_propeller(p: VehicleParams, u0: float) -> float:
    """Propeller speed nu [rev/s] that balances surge drag at ``u0`` with beta = w = q = 0."""
    from scipy.optimize import brentq

    if u0 <= 0:
        raise ValueError("cruise speed must be > 0")

    def surge_force(nu):
        d = Dynamics(p, nu, tau_f=math.inf)
        return d._rhs(u0, 0.0, 0.0, 0.0, False)[0][0]

    hi = 1.0
    while surge_force(hi) <= 0:
        hi *= 2.0
        if hi > 1e4:
            raise ValueError(f"no propeller speed up to 1e4 rev/s reaches {u0} m/s")
    return brentq(surge_force, 0.0, hi, xtol=1e-12, rtol=1e-14)


def trim_state(u0: float) -> np.ndarray:
    """The operating point ("origin" of eq. 25): cruise surge, everything else zero."""
    x = np.zeros(NX)
    x[IU] = u0
    return x
