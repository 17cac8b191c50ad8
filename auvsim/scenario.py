"""Scenario files: YAML in, a validated, frozen ``Scenario`` out.

Validated at the boundary with pydantic (``extra="forbid"``): every problem is
reported at once as ``file: dotted.key: message``. YAML is only ever read with
``yaml.safe_load``. Nothing downstream of this module reads YAML dicts.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

Pos = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]


class ScenarioError(Exception):
    """Bad user input; ``problems`` holds one readable line per problem."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class Initial(_M):
    offset_m: Finite = Field(description="tracking error at t = 0 [m], positive = above the reference")
    pitch_rad: Annotated[float, Field(ge=-math.pi, le=math.pi, allow_inf_nan=False)] = 0.0
    surge_mps: Pos | None = Field(None, description="initial surge speed; default the cruise speed")
    heave_mps: Finite = 0.0
    pitch_rate_radps: Finite = 0.0


class Reference(_M):
    altitude_m: Pos = 50.0


class Sinusoid(_M):
    amplitude_m: NonNeg
    wavelength_m: Pos


class SeaFloorSpec(_M):
    model: Literal["flat", "filtered_noise", "profile"] = "filtered_noise"
    tau_s: Pos = 20.0
    sigma_radps: NonNeg = 5e-4
    csv: str | None = Field(None, description="profile: CSV of distance_m, height_m (relative to the scenario file)")
    sinusoid: Sinusoid | None = None

    @model_validator(mode="after")
    def _profile(self):
        if self.model == "profile" and (self.csv is None) == (self.sinusoid is None):
            raise ValueError("model 'profile' needs exactly one of 'csv' or 'sinusoid'")
        if self.model != "profile" and (self.csv is not None or self.sinusoid is not None):
            raise ValueError(f"'csv' and 'sinusoid' belong to model 'profile', not {self.model!r}")
        return self


class AltitudeSensor(_M):
    std_m: NonNeg = 0.05


class PitchSensor(_M):
    std_rad: NonNeg = 0.0035


class PitchRateSensor(_M):
    std_radps: NonNeg = 0.002


class SpeedSensor(_M):
    std_mps: NonNeg = 0.01


class Sensors(_M):
    altitude: AltitudeSensor = AltitudeSensor()
    pitch: PitchSensor | None = None
    pitch_rate: PitchRateSensor | None = None
    surge: SpeedSensor | None = None
    heave: SpeedSensor | None = None


class StateStd(_M):
    """Standard deviations per state, in the state's units (m/s, m/s, rad/s, rad, m, rad/s)."""

    u: NonNeg
    w: NonNeg
    q: NonNeg
    theta: NonNeg
    kappa: NonNeg
    x_f: NonNeg


class ProcessStd(StateStd):
    """Process noise per control step; ``x_f: null`` derives it from the sea-floor model
    (``sigma_f sqrt(2 dt / tau_f)``, or a small floor for flat and profile floors)."""

    u: NonNeg = 1e-3
    w: NonNeg = 1e-3
    q: NonNeg = 1e-3
    theta: NonNeg = 1e-4
    kappa: NonNeg = 1e-3
    x_f: NonNeg | None = None


class InitialStd(StateStd):
    """Initial estimate uncertainty; ``kappa: null`` takes the altitude sensor's std,
    ``x_f: null`` the sea floor's sigma_radps (or a small floor)."""

    u: NonNeg = 0.1
    w: NonNeg = 0.1
    q: NonNeg = 0.05
    theta: NonNeg = 0.2
    kappa: NonNeg | None = None
    x_f: NonNeg | None = None


class Estimator(_M):
    kind: Literal["ekf", "truth"] = "ekf"
    # innovation gate: reject a measurement whose normalised innovation squared exceeds the
    # chi-square quantile of this probability (null: no gate)
    gate_probability: Annotated[float, Field(gt=0, lt=1, allow_inf_nan=False)] | None = 0.9999
    process_std: ProcessStd = ProcessStd()
    initial_std: InitialStd = InitialStd()


class Weights(_M):
    mode: Literal["constant", "state_dependent"]
    Pc: Pos = 150.0
    Rc: NonNeg = 10.0
    a: NonNeg = 0.2
    b: Pos = 5.0
    dbeta: NonNeg = 0.0  # weight on (beta_i - beta_{i-1})^2, the first move against the last applied input


class StateBounds(_M):
    pitch_max_rad: Annotated[float, Field(gt=0, le=math.pi, allow_inf_nan=False)] | None = None
    altitude_min_m: Pos | None = None
    slack_weight: Pos = 1e4  # linear and quadratic penalty on each slack


class SolverSpec(_M):
    max_iter: Annotated[int, Field(ge=1, le=10000)] = 250
    eps_abs: Pos = 1e-8
    eps_rel: Pos = 1e-9


class LTVSpec(_M):
    trust_region_rad: Pos | None = None  # |beta_i - beta*_i| <= this (the linearisation point)
    linearise_about: Literal["shifted_tail", "free_response"] = "shifted_tail"


class NMPCSpec(_M):
    max_iter: Annotated[int, Field(ge=1, le=10000)] = 100  # IPOPT iterations per step
    max_time_s: Pos = 1.0  # IPOPT wall-time limit per step
    tol: Pos = 1e-8


class Controller(_M):
    model: Literal["lti", "ltv", "nmpc"]
    horizon_steps: Annotated[int, Field(ge=1, le=500)] = 30
    beta_max_rad: Annotated[float, Field(gt=0, le=math.pi / 2, allow_inf_nan=False)] = 0.5
    beta_rate_max_radps: Pos | None = None  # |beta_i - beta_{i-1}| <= this * dt_s
    sqp_iterations: Annotated[int, Field(ge=1, le=50)] = 1  # ltv: linearisations per step (1 = the paper)
    weights: Weights
    state_bounds: StateBounds = StateBounds()
    solver: SolverSpec = SolverSpec()
    ltv: LTVSpec = LTVSpec()
    nmpc: NMPCSpec = NMPCSpec()


class Metrics(_M):
    settle_band_m: Pos = 1.0
    hold_s: NonNeg = 20.0


class Simulation(_M):
    substeps: Annotated[int, Field(ge=1, le=1000)] = 10


class Scenario(_M):
    name: Annotated[str, Field(min_length=1, max_length=200, pattern=r"^[A-Za-z0-9._-]+$")]
    description: str = ""
    duration_s: Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)] = 250.0
    dt_s: Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)] = 0.2
    seed: Annotated[int, Field(ge=0, lt=2**63)] = 0
    vehicle: str = "default"
    cruise_speed_mps: Pos = 1.5
    initial: Initial
    reference: Reference = Reference()
    seafloor: SeaFloorSpec = SeaFloorSpec()
    sensors: Sensors = Sensors()
    estimator: Estimator = Estimator()
    controller: Controller
    metrics: Metrics = Metrics()
    simulation: Simulation = Simulation()

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.dt_s))


def _num(data, *path, bad=frozenset()):
    """A numeric value at ``path`` of the raw mapping, or the schema default, or None
    (also None when the field itself failed validation: its error is reported already)."""
    if path in bad:
        return None
    d = data
    for p in path:
        if not isinstance(d, dict) or p not in d:
            return _DEFAULTS.get(path)
        d = d[p]
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d):
        return None
    return float(d)


_DEFAULTS = {("reference", "altitude_m"): 50.0, ("duration_s",): 250.0, ("dt_s",): 0.2}


def combination_problems(data: dict, bad: frozenset = frozenset()) -> list[str]:
    """Checks across keys, run on the raw mapping so that they are reported together with
    field errors (pydantic would skip a model validator when any field fails).
    ``bad``: locations (tuples of keys) whose own validation failed."""
    problems = []

    def num(*path):
        return _num(data, *path, bad=bad)

    ref = num("reference", "altitude_m")
    off = num("initial", "offset_m")
    if ref is not None and ref > 0 and off is not None and off <= -ref:
        problems.append(f"initial.offset_m: {off:g} m puts the vehicle at or below the floor "
                        f"(reference.altitude_m is {ref:g}); it must be greater than {-ref:g}")
    amin = num("controller", "state_bounds", "altitude_min_m")
    if ref is not None and amin is not None and amin >= ref:
        problems.append(f"controller.state_bounds.altitude_min_m: {amin:g} m must be below "
                        f"reference.altitude_m ({ref:g} m)")
    ctrl = data.get("controller") if isinstance(data.get("controller"), dict) else {}
    model = ctrl.get("model")
    if model in ("lti", "nmpc"):
        k = ctrl.get("sqp_iterations")
        if isinstance(k, int) and not isinstance(k, bool) and k != 1:
            problems.append(f"controller.sqp_iterations: {k} re-linearisations apply to model 'ltv' only, "
                            f"not {model!r}")
        if isinstance(ctrl.get("ltv"), dict) and ctrl["ltv"]:
            problems.append(f"controller.ltv: options for model 'ltv', given with model {model!r}")
    dur, dt = num("duration_s"), num("dt_s")
    if dur is not None and dt is not None and dur > 0 and dt > 0:
        if dur < dt:
            problems.append(f"duration_s: {dur:g} s is shorter than one step (dt_s is {dt:g} s)")
        elif dur / dt > 5e6:
            problems.append(f"duration_s: {dur:g} s at dt_s {dt:g} s is more than 5,000,000 steps")
    return problems


def _fmt_loc(loc) -> str:
    return ".".join(str(p) for p in loc) if loc else "<top>"


def scenario_from_dict(data, source: str) -> Scenario:
    """Validate a mapping; raise ``ScenarioError`` listing every problem as ``source: key: message``."""
    if data is None:
        raise ScenarioError([f"{source}: the file is empty; expected a scenario mapping"])
    if not isinstance(data, dict):
        raise ScenarioError([f"{source}: expected a mapping of scenario keys at the top level, got {type(data).__name__}"])
    problems = []
    bad = set()
    try:
        sc = Scenario.model_validate(data)
    except ValidationError as exc:
        sc = None
        for err in exc.errors(include_url=False):
            bad.add(tuple(str(p) for p in err["loc"]))
            loc = list(err["loc"])
            msg = err["msg"]
            if err["type"] == "extra_forbidden":
                msg = "unknown key"
            elif err["type"] == "missing":
                msg = "required key is missing"
            elif err["type"] == "value_error":
                msg = msg.removeprefix("Value error, ")
            problems.append(f"{source}: {_fmt_loc(loc)}: {msg}")
    problems.extend(f"{source}: {p}" for p in combination_problems(data, frozenset(bad)))
    if problems:
        raise ScenarioError(problems)
    return sc


def parse_yaml(text: str, source: str):
    """The bounded safe loader (:mod:`auvsim.yamlsafe`) with line/column in the error message."""
    from . import yamlsafe

    try:
        return yamlsafe.load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError([f"{source}: invalid YAML: {yaml_error_text(exc, text)}"]) from None


def yaml_error_text(exc, text: str) -> str:
    """``line L, column C: problem`` for any PyYAML error (a reader error has only a position)."""
    mark = getattr(exc, "problem_mark", None)
    if mark is not None:
        where = f"line {mark.line + 1}, column {mark.column + 1}: "
    elif isinstance(exc, yaml.reader.ReaderError):
        pos = exc.position
        where = f"line {text.count(chr(10), 0, pos) + 1}, column {pos - (text.rfind(chr(10), 0, pos) + 1) + 1}: "
    else:
        where = ""
    if isinstance(exc, yaml.reader.ReaderError):
        problem = f"unacceptable character #x{exc.character if isinstance(exc.character, int) else ord(exc.character):04x}: {exc.reason}"
    else:
        problem = getattr(exc, "problem", None) or str(exc)
    return f"{where}{problem}"


def read_text(path: Path) -> str:
    """The file's text byte for byte (no newline translation), bounded in size."""
    from .yamlsafe import FileTooLarge, read_bounded

    try:
        return read_bounded(path, "file").decode("utf-8")
    except FileTooLarge as exc:
        raise ScenarioError([f"{path}: invalid YAML: {exc}"]) from None
    except FileNotFoundError:
        raise ScenarioError([f"{path}: no such file"]) from None
    except IsADirectoryError:
        raise ScenarioError([f"{path}: is a directory, expected a scenario YAML file"]) from None
    except UnicodeDecodeError:
        raise ScenarioError([f"{path}: not a UTF-8 text file"]) from None
    except OSError as exc:
        raise ScenarioError([f"{path}: cannot read ({exc.strerror or exc})"]) from None


def load_scenario(path: str | Path) -> tuple[Scenario, str]:
    """Read and validate a scenario file; return the scenario and its full text."""
    path = Path(path)
    text = read_text(path)
    return scenario_from_dict(parse_yaml(text, str(path)), str(path)), text
