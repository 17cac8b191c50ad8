"""Vehicle parameter files: the schema (pydantic), loading and scaling of the REMUS 100 model's.

A vehicle file (``auvsim/data/remus100.yaml`` is the default) holds the
parameters of eqs. (1)-(12) in SI units. It is validated at the boundary: every
problem is reported at once as ``file: dotted.key: message``.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from annotated_types import Len
from pydantic import Field, ValidationError

from ..core.specs import Finite, Pos
from ..core.specs import Spec as _M

Row3 = Annotated[list[Finite], Len(3, 3)]
Matrix3 = Annotated[list[Row3], Len(3, 3)]


class VehicleError(ValueError):
    """A vehicle parameter file that cannot be used; ``problems`` lists each issue."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems


class RudderSpec(_M):
    """The stern planes as one wing (eqs. 4-11)."""

    span_bw_m: Pos = Field(description="span b_w [m]")
    chord_cw_m: Pos = Field(description="chord c_w [m]")
    C_zow_per_rad: Finite = Field(description="lift slope C_zow [1/rad]")
    C_xow: Finite = Field(description="profile drag coefficient C_xow [1]")
    d_aw_m: Finite = Field(description="signed x position d_aw of the rudder [m], negative = aft")
    quadratic_lift: Literal["odd", "literal"] = Field(
        description="eq. (7): 'odd' = 2.1 (eps+beta)|eps+beta|, 'literal' = 2.1 (eps+beta)^2"
    )


class PropellerSpec(_M):
    """The propeller (eq. 12)."""

    diameter_Dp_m: Pos = Field(description="diameter D_p [m]")
    Ct: Annotated[list[Finite], Len(4, 4)] = Field(description="thrust polynomial C_t0..C_t3 in the advance ratio [1]")
    C_n: Finite = Field(description="normal-force coefficient C_n [1]")
    D_ap_m: Finite = Field(description="signed x position D_ap of the propeller [m], negative = aft")


class VehicleSpec(_M):
    """A vehicle file: the parameters of eqs. (1)-(12), SI units."""

    name: str = Field(description="vehicle name")
    rho_kgpm3: Pos = Field(description="water density rho [kg/m^3]")
    mass_kg: Pos = Field(description="mass m [kg]")
    inertia_MI: Matrix3 = Field(
        description="M_I of eq. (1), rigid body plus added mass, rows u, w, q "
        "[kg, kg m; kg m, kg m^2]; symmetric positive definite"
    )
    damping_Dh: Matrix3 = Field(description="D_h of eq. (1), multiplied by u [kg/m, kg; kg, kg m]")
    rudder: RudderSpec
    propeller: PropellerSpec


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
    nu: float = 0.0  # rev/s, the propeller speed: set by the trim (auvsim.vehicle.remus100.trim)
    MI_inv: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "MI_inv", np.linalg.inv(self.MI))

    @property
    def Sw(self) -> float:
        """Rudder surface b_w c_w [m^2] (eq. 9)."""
        return self.bw * self.cw

    @classmethod
    def from_spec(cls, s: VehicleSpec) -> VehicleParams:
        """The parameters of a validated vehicle file."""
        r, p = s.rudder, s.propeller
        return cls(
            name=s.name,
            rho=float(s.rho_kgpm3),
            m=float(s.mass_kg),
            MI=np.array(s.inertia_MI, dtype=float),
            Dh=np.array(s.damping_Dh, dtype=float),
            bw=float(r.span_bw_m),
            cw=float(r.chord_cw_m),
            Czo=float(r.C_zow_per_rad),
            Cxo=float(r.C_xow),
            daw=float(r.d_aw_m),
            quadratic_lift_odd=r.quadratic_lift == "odd",
            Dp=float(p.diameter_Dp_m),
            Ct=tuple(float(c) for c in p.Ct),
            Cn=float(p.C_n),
            Dap=float(p.D_ap_m),
        )


def scaled(p: VehicleParams, length_scale: float) -> VehicleParams:
    """The vehicle ``length_scale`` times larger by geometric similitude at the same speed:
    lengths x L, areas x L^2, mass x L^3; each entry of M_I and D_h by its dimension
    (M_I: kg x L^3, kg m x L^4, kg m^2 x L^5 for entries with no, one, two q indices; D_h,
    which eq. (1) multiplies by u: kg/m x L^2, kg x L^3, kg m x L^4); density and every
    dimensionless coefficient (C_zow, C_xow, Ct, C_n, the lift shape) unchanged. The trim
    propeller speed follows from the scaled vehicle (it falls as 1/L at the same advance
    ratio). ``length_scale == 1`` returns ``p`` itself."""
    L = float(length_scale)
    if L == 1.0:
        return p
    q = np.array([0, 0, 1])  # how many of the two indices of an entry are the pitch (q) row/column
    extra = q[:, None] + q[None, :]
    return VehicleParams(
        name=f"{p.name} x{L:g}",
        rho=p.rho,
        m=p.m * L**3,
        MI=p.MI * L ** (3.0 + extra),
        Dh=p.Dh * L ** (2.0 + extra),
        bw=p.bw * L,
        cw=p.cw * L,
        Czo=p.Czo,
        Cxo=p.Cxo,
        daw=p.daw * L,
        quadratic_lift_odd=p.quadratic_lift_odd,
        Dp=p.Dp * L,
        Ct=p.Ct,
        Cn=p.Cn,
        Dap=p.Dap * L,
    )


def as_dict(p: VehicleParams) -> dict:
    """The parameters in the layout of a vehicle file (for the results file's provenance)."""
    return {
        "name": p.name,
        "rho_kgpm3": p.rho,
        "mass_kg": p.m,
        "inertia_MI": np.asarray(p.MI).tolist(),
        "damping_Dh": np.asarray(p.Dh).tolist(),
        "rudder": {
            "span_bw_m": p.bw,
            "chord_cw_m": p.cw,
            "C_zow_per_rad": p.Czo,
            "C_xow": p.Cxo,
            "d_aw_m": p.daw,
            "quadratic_lift": "odd" if p.quadratic_lift_odd else "literal",
        },
        "propeller": {"diameter_Dp_m": p.Dp, "Ct": list(p.Ct), "C_n": p.Cn, "D_ap_m": p.Dap},
    }


def _known_keys(spec_cls, loc) -> list[str]:
    """The keys of the block of ``spec_cls`` at ``loc`` (a dotted location's parts), or []."""
    import typing

    model = spec_cls
    for part in loc:
        field = getattr(model, "model_fields", {}).get(part)
        todo, model = [getattr(field, "annotation", None)], None
        while todo and model is None:
            t = todo.pop()
            if isinstance(t, type) and hasattr(t, "model_fields"):
                model = t
            else:
                todo.extend(typing.get_args(t))
        if model is None:
            return []
    return list(getattr(model, "model_fields", {}))


def _message(err, spec_cls=None) -> str:
    if err["type"] == "extra_forbidden":
        import difflib

        loc = [str(p) for p in err["loc"] if not isinstance(p, int)]
        near = difflib.get_close_matches(loc[-1], _known_keys(spec_cls, loc[:-1]), n=1, cutoff=0.6) if loc else []
        return f"unknown key; did you mean {near[0]!r}?" if near else "unknown key"
    if err["type"] == "missing":
        return "missing"
    return err["msg"]


def validated(spec_cls, data, source: str):
    """``data`` validated by the pydantic spec ``spec_cls``; every problem as ``source: key: message``
    (raises :class:`VehicleError`)."""
    if not isinstance(data, dict):
        raise VehicleError([f"{source}: <top>: expected a mapping, got {type(data).__name__}"])
    try:
        return spec_cls.model_validate(data)
    except ValidationError as exc:
        probs = []
        for err in exc.errors(include_url=False):
            loc = ".".join(str(p) for p in err["loc"] if not isinstance(p, int)) or "<top>"
            probs.append(f"{source}: {loc}: {_message(err, spec_cls)}")
        raise VehicleError(list(dict.fromkeys(probs))) from None


def vehicle_from_dict(data, source: str = "<vehicle>") -> VehicleParams:
    """Validate a vehicle mapping (the layout of ``remus100.yaml``) and build the parameters."""
    spec = validated(VehicleSpec, data, source)
    MI = np.array(spec.inertia_MI, dtype=float)
    if not np.allclose(MI, MI.T) or np.any(np.linalg.eigvalsh(0.5 * (MI + MI.T)) <= 0):
        raise VehicleError([f"{source}: inertia_MI: must be symmetric positive definite"])
    return VehicleParams.from_spec(spec)


def default_vehicle_text(resource: str = "remus100.yaml") -> str:
    """The text of a model's own parameter file (default: the REMUS 100 class vehicle's)."""
    return resources.files("auvsim").joinpath(f"data/{resource}").read_text()


def read_vehicle_file(spec: str, base_dir: Path | None = None, resource: str = "remus100.yaml"):
    """``"default"`` (the packaged ``resource``) or a vehicle YAML path: ``(mapping, text, source)``."""
    import yaml

    from ..core import yamlsafe

    if spec == "default":
        text, source = default_vehicle_text(resource), f"{resource} (default)"
    else:
        path = Path(spec)
        if base_dir is not None and not path.is_absolute():
            path = base_dir / path
        try:
            text = yamlsafe.read_bounded(path, "vehicle file").decode("utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise VehicleError(
                [f"{path}: cannot read vehicle file ({getattr(exc, 'strerror', None) or exc})"]
            ) from None
        source = str(path)
    try:
        data = copy.deepcopy(_parsed(text))
    except yaml.YAMLError as exc:
        raise VehicleError([f"{source}: invalid YAML: {yamlsafe.error_text(exc, text)}"]) from None
    return data, text, source


def load_vehicle(spec: str, base_dir: Path | None = None) -> tuple[VehicleParams, str]:
    """Load ``"default"`` or a vehicle YAML path; return the parameters and the file text."""
    data, text, source = read_vehicle_file(spec, base_dir)
    return vehicle_from_dict(data, source), text


@functools.lru_cache(maxsize=16)
def _parsed(text: str):
    """The YAML document of a vehicle file's text, parsed once per process and text (about 10 ms
    of a sweep case's ~13 ms of set-up; keyed by the text itself, so an edited file is parsed
    again). Callers get a deep copy."""
    from ..core import yamlsafe

    return yamlsafe.load(text)


def filter_coefficients(tau_f: float, sigma_f: float) -> tuple[float, float]:
    """``(a_f, b_f)`` of eq. (13), ``x_f_dot = a_f x_f + b_f xi``; ``tau_f = inf``: (0, 0)."""
    if not math.isfinite(tau_f):
        return 0.0, 0.0
    return -1.0 / tau_f, sigma_f * math.sqrt(2.0 / tau_f)
