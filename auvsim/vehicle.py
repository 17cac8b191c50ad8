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

    from . import yamlsafe

    if spec == "default":
        text, source = default_vehicle_text(), "remus100.yaml (default)"
    else:
        path = Path(spec)
        if base_dir is not None and not path.is_absolute():
            path = base_dir / path
        try:
            text = yamlsafe.read_bounded(path, "vehicle file").decode("utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise VehicleError([f"{path}: cannot read vehicle file ({getattr(exc, 'strerror', None) or exc})"]) from None
        source = str(path)
    try:
        data = yamlsafe.load(text)
    except yaml.YAMLError as exc:
        from .scenario import yaml_error_text

        raise VehicleError([f"{source}: invalid YAML: {yaml_error_text(exc, text)}"]) from None
    return vehicle_from_dict(data, source), text


class Dynamics:
    """Continuous dynamics ``x_dot = f(x, beta, xi)`` (eq. 19) and analytic Jacobians.

    ``nu`` (propeller speed, rev/s) is fixed at construction; the floor term of
    eq. (16) is ``C_f x_f`` with ``C_f = 1`` and eq. (13) reads
    ``x_f_dot = -x_f / tau_f + sigma_f sqrt(2 / tau_f) xi`` (``tau_f = inf`` and
    ``sigma_f = 0`` give a floor that keeps its current slope rate). The arithmetic
    is in :mod:`auvsim.kernels` (compiled when numba is available).
    """

    def __init__(self, p: VehicleParams, nu: float, tau_f: float = 20.0, sigma_f: float = 0.0):
        from . import kernels

        self.p = p
        self.nu = float(nu)
        self.P = kernels.pack_params(p, self.nu, tau_f, sigma_f)
        self.a_f = float(self.P[34])
        self.b_f = float(self.P[35])
        self._k = kernels
        self._jr = np.zeros((3, 4))

    def surge_force(self, u: float) -> float:
        """Net surge force [N] at ``(u, w, q, beta) = (u, 0, 0, 0)`` (zero at trim)."""
        return float(self._k.rhs(self.P, float(u), 0.0, 0.0, 0.0, self._jr, False)[0])

    def f(self, x, beta: float, xi: float = 0.0, out: np.ndarray | None = None) -> np.ndarray:
        """``x_dot`` of eq. (19) at state ``x`` (6,), rudder ``beta`` and floor noise ``xi``."""
        if out is None:
            out = np.empty(NX)
        return self._k.f_cont(self.P, np.asarray(x, dtype=float), float(beta), float(xi), out, self._jr)

    def jacobians(self, x, beta: float, A: np.ndarray | None = None, B: np.ndarray | None = None):
        """Continuous Jacobians ``A = df/dx`` (6, 6) and ``B = df/dbeta`` (6,) at ``xi = 0``."""
        if A is None:
            A = np.zeros((NX, NX))
        if B is None:
            B = np.zeros(NX)
        self._k.jac_cont(self.P, np.asarray(x, dtype=float), float(beta), A, B, self._jr)
        return A, B

    # -- discrete internal model (eqs. 20-21) -------------------------------------------
    def euler_step(self, x, beta: float, h: float, out: np.ndarray | None = None) -> np.ndarray:
        """``x_{k+1} = x_k + h f(x_k, beta_k, 0)`` (eqs. 20-21)."""
        if out is None:
            out = np.empty(NX)
        return self._k.euler_step(self.P, np.asarray(x, dtype=float), float(beta), float(h), out, self._jr)

    def euler_jacobians(self, x, beta: float, h: float, A=None, B=None):
        """Jacobians of ``euler_step``: ``I + h df/dx`` and ``h df/dbeta``."""
        if A is None:
            A = np.zeros((NX, NX))
        if B is None:
            B = np.zeros(NX)
        self._k.euler_jac(self.P, np.asarray(x, dtype=float), float(beta), float(h), A, B, self._jr)
        return A, B


def trim_propeller(p: VehicleParams, u0: float) -> float:
    """Propeller speed nu [rev/s] that balances surge drag at ``u0`` with beta = w = q = 0."""
    from scipy.optimize import brentq

    if u0 <= 0:
        raise ValueError("cruise speed must be > 0")

    def surge_force(nu):
        return Dynamics(p, nu, tau_f=math.inf).surge_force(u0)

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
