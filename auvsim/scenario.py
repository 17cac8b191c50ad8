"""Scenario files: YAML in, a validated, frozen ``Scenario`` out. Owns the file's format (its
blocks and keys as pydantic models), the model of the registered sea floors, estimators and
controllers (:func:`scenario_model`), reading and validating a file, and a scenario's origin and
variants; the wording of its problems is :mod:`auvsim.scenario_check`.

Validated at the boundary with pydantic (``extra="forbid"``): every problem is
reported at once as ``file: dotted.key: message``. YAML is only ever read with
``yaml.safe_load``. Nothing downstream of this module reads YAML dicts.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Union

import yaml
from pydantic import Discriminator, Field, PrivateAttr, Tag, ValidationError, create_model, field_validator

from .core import registry
from .core.errors import ScenarioError
from .core.specs import Finite, NonNeg, Pos
from .core.specs import Spec as _M
from .estimation.spec import EKFSpec
from .scenario_check import SHORTHANDS, UNIT_SUFFIXES, combination_problems, validation_problems  # noqa: F401 - UNIT_SUFFIXES, combination_problems: importable here
from .scenario_check import UNIONS as _UNIONS
from .seafloor import SeaFloorSpec


class Initial(_M):
    """The state at t = 0."""

    offset_m: Finite = Field(
        description="tracking error kappa at t = 0 [m] (altitude - reference, positive = above the reference); required"
    )
    pitch_rad: Annotated[float, Field(ge=-math.pi, le=math.pi, allow_inf_nan=False)] = Field(
        0.0, description="pitch theta at t = 0, relative to the floor (eq. 15), nose up positive [rad]; default 0"
    )
    surge_mps: Pos | None = Field(None, description="surge speed u at t = 0 [m/s]; default null: the cruise speed")
    heave_mps: Finite = Field(0.0, description="heave speed w at t = 0, body z down [m/s]; default 0")
    pitch_rate_radps: Finite = Field(0.0, description="pitch rate q at t = 0, nose up positive [rad/s]; default 0")


class VehicleRef(_M):
    """A vehicle model, its parameter file and a size: ``length_scale`` L scales it by geometric
    similitude at the same cruise speed (lengths x L, areas x L^2, mass x L^3; see docs/model.md)."""

    model: str = Field("remus100", description="the vehicle model (auvsim vehicles lists them); default remus100")
    file: str = Field(
        "default",
        description="'default' (the model's own parameters) or a vehicle YAML path, relative "
        "to the scenario file; default 'default'",
    )

    @field_validator("model")
    @classmethod
    def _registered_model(cls, v: str) -> str:
        from .vehicle.models import VEHICLES

        if v not in VEHICLES:
            raise ValueError(
                f"{v!r} is not a vehicle model; known: {', '.join(repr(n) for n in VEHICLES)} "
                "(auvsim vehicles lists them)"
            )
        return v

    length_scale: Annotated[float, Field(gt=0, le=100, allow_inf_nan=False)] = Field(
        1.0, description="size L relative to the file's [1]: lengths x L, areas x L^2, mass x L^3; default 1"
    )


class Reference(_M):
    """The reference altitude above the floor."""

    altitude_m: Pos = Field(
        50.0, description="reference altitude above the floor [m] (kappa = altitude - this); default 50"
    )


def _noise(name: str, key: str, default: float, unit: str, what: str) -> type[_M]:
    """A sensor's block: its Gaussian noise std under the key ``key`` (``y = H x + eta``, eq. 18)."""
    return create_model(
        name,
        __base__=_M,
        __doc__=f"{what}: Gaussian noise std [{unit}]",
        **{key: (NonNeg, Field(default, description=f"{what}: Gaussian noise std [{unit}]; default {default:g}"))},
    )


AltitudeSensor = _noise("AltitudeSensor", "std_m", 0.05, "m", "altimeter (eq. 18), reported as altitude - reference")
PitchSensor = _noise("PitchSensor", "std_rad", 0.0035, "rad", "pitch relative to the floor")
PitchRateSensor = _noise("PitchRateSensor", "std_radps", 0.002, "rad/s", "pitch rate")
SpeedSensor = _noise("SpeedSensor", "std_mps", 0.01, "m/s", "surge or heave speed")


class Sensors(_M):
    """The sensors: the altimeter always; pitch, pitch rate, surge, heave if given."""

    altitude: AltitudeSensor = Field(
        AltitudeSensor(), description="the altimeter, always present; default {std_m: 0.05}"
    )
    pitch: PitchSensor | None = Field(
        None, description="pitch sensor (theta, relative to the floor); default null: none (give {} for std_rad 0.0035)"
    )
    pitch_rate: PitchRateSensor | None = Field(
        None, description="pitch-rate sensor (q); default null: none (give {} for std_radps 0.002)"
    )
    surge: SpeedSensor | None = Field(
        None, description="surge-speed sensor (u); default null: none (give {} for std_mps 0.01)"
    )
    heave: SpeedSensor | None = Field(
        None, description="heave-speed sensor (w); default null: none (give {} for std_mps 0.01)"
    )


class Metrics(_M):
    """The verdict rule: within the band from the settling time on, settled ``hold_s`` before the end;
    converged runs whose input oscillation exceeds ``oscillation_max_rad`` are "converged, oscillating"."""

    settle_band_m: Pos = Field(
        1.0, description="converged: |tracking error| <= this from the settling time to the end [m]; default 1"
    )
    hold_s: NonNeg = Field(20.0, description="converged: settled at least this long before the end [s]; default 20")
    oscillation_max_rad: Pos = Field(
        1.0, description="input oscillation above which a converged run is 'converged, oscillating' [rad]; default 1"
    )
    transient_s: NonNeg = Field(
        60.0, description="NEES statistics: the transient is t < transient_s, cruise after [s]; default 60"
    )


class Simulation(_M):
    """The plant's integration: RK4 sub-steps per control period."""

    substeps: Annotated[int, Field(ge=1, le=1000)] = Field(
        10, description="RK4 sub-steps of the plant per control period (also the rk4 EKF's) [1]; default 10"
    )
    stop_when_decided: bool = Field(
        False,
        description="end a run once converged: within metrics.settle_band_m for "
        "metrics.hold_s after settling [true/false]; default false "
        "(auvsim sweep and auvsim tune: true)",
    )


class Output(_M):
    """What a run records beyond the closed loop's time series."""

    predictions: bool = Field(
        False,
        description="record each step's plan: the planned inputs and the predicted "
        "states over the horizon (prediction/beta_rad, prediction/state) "
        "[true/false]; default false",
    )


class _ScenarioFields(_M):
    """The fields of a scenario, in file order; ``seafloor``, ``estimator`` and ``controller``
    are placeholders that :func:`scenario_model` replaces by the registered models' specs."""

    name: Annotated[str, Field(min_length=1, max_length=200, pattern=r"^[A-Za-z0-9._-]+$")] = Field(
        description="the scenario's name (letters, digits, . _ -): the default output results/<name>.h5; required"
    )
    description: str = Field("", description="one line of free text (auvsim scenarios shows it); default empty")
    duration_s: Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)] = Field(
        250.0, description="simulated time [s] (round(duration_s / dt_s) control steps); default 250"
    )
    dt_s: Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)] = Field(
        0.2, description="control period: one MPC and EKF step [s]; default 0.2"
    )
    seed: Annotated[int, Field(ge=0, lt=2**63)] = Field(
        0, description="seed of every random stream (sea floor, sensors, sampled initial estimate); default 0"
    )
    vehicle: str | VehicleRef = Field(
        "default",
        description="'default', a vehicle YAML path, or {model, file, length_scale}; default 'default' (remus100)",
    )
    cruise_speed_mps: Pos = Field(
        1.5,
        description="cruise speed [m/s] (the operating point of eq. 25); default "
        "the vehicle model's own (remus100: 1.5, dsrv: 4.11)",
    )
    initial: Initial = Field(
        description="the state at t = 0 (offset_m required, the rest default to the trim); required"
    )
    reference: Reference = Field(Reference(), description="the reference altitude; default {altitude_m: 50}")
    seafloor: SeaFloorSpec = Field(
        SeaFloorSpec(),
        description="the sea floor (eq. 13 or a height profile); default filtered_noise, tau_s 20, sigma_radps 5e-4",
    )
    sensors: Sensors = Field(Sensors(), description="the sensors (eq. 18); default the altimeter only (std_m 0.05)")
    estimator: EKFSpec = Field(
        EKFSpec(),
        description="the estimator: kind ekf (default, the EKF) or truth (the controller sees the true state)",
    )
    controller: dict = Field(
        description="the controller: model lti | ltv | nmpc | open_loop (or a plug-in's) and its keys; required"
    )
    metrics: Metrics = Field(
        Metrics(), description="the verdict rule and NEES windows; default settle_band_m 1, hold_s 20"
    )
    simulation: Simulation = Field(Simulation(), description="the plant's integration; default {substeps: 10}")
    output: Output = Field(
        Output(),
        description="what a run records beyond the time series (output.predictions); default {predictions: false}",
    )


class Scenario(_M):
    """A validated scenario (frozen, SI units). Instances come from :func:`scenario_from_dict`,
    whose model (a subclass of this one) knows every registered sea floor and controller.
    Scenarios made by the library API (:mod:`auvsim.api`) also remember where they came from
    (the mapping, its text, folder and source name) so that variants and results can be made."""

    _origin: tuple | None = PrivateAttr(None)  # (data, text, base_dir, source): with_origin

    def variant(self, changes: dict) -> Scenario:
        """A copy with ``changes`` (dotted key -> value, e.g. ``{"controller.horizon_steps": 40}``)
        applied and validated again; raises ``ScenarioError`` listing every problem."""
        return variant(self, changes)

    @property
    def vehicle_ref(self) -> VehicleRef:
        """The vehicle as ``{file, length_scale}`` whichever form the file used."""
        return self.vehicle if isinstance(self.vehicle, VehicleRef) else VehicleRef(file=self.vehicle)

    @property
    def n_steps(self) -> int:
        """Control steps of the run: ``round(duration_s / dt_s)``."""
        return int(round(self.duration_s / self.dt_s))


_model_cache: dict = {}


def _tag_of(key: str):
    def tag(v):
        return v.get(key) if isinstance(v, dict) else getattr(v, key, None)

    return tag


def _union(entries, key: str):
    """A union tagged by the registered names (``key``, e.g. ``model:``), each name its own
    member, so that validation errors always carry the name as their second location element."""
    members = [Annotated[e.spec, Tag(name)] for name, e in entries.items()]
    if len(members) == 1:
        return members[0]
    # Union of a runtime tuple (no `|` spelling exists for it): ruff's UP007 fix would make it a tuple
    return Annotated[Union[tuple(members)], Discriminator(_tag_of(key))]  # noqa: UP007


def scenario_model() -> type[Scenario]:
    """The scenario model for the sea floors and controllers registered now."""
    registry.discover()  # the installed plug-ins (entry points), once per process
    if _model_cache.get("version") != registry.version():
        fields = {}
        for k, f in _ScenarioFields.model_fields.items():
            fields[k] = (_union(*_UNIONS[k]), f) if k in _UNIONS else (f.annotation, f)
        if "controller" in fields:
            fields["controller"] = (
                fields["controller"][0],
                Field(description=_ScenarioFields.model_fields["controller"].description),
            )
        _model_cache["model"] = create_model("Scenario", __base__=Scenario, __doc__=Scenario.__doc__, **fields)
        _model_cache["version"] = registry.version()
    return _model_cache["model"]


def scenario_from_dict(data, source: str) -> Scenario:
    """Validate a mapping; raise ``ScenarioError`` listing every problem as ``source: key: message``."""
    if data is None:
        raise ScenarioError([f"{source}: the file is empty; expected a scenario mapping"])
    if not isinstance(data, dict):
        raise ScenarioError(
            [f"{source}: expected a mapping of scenario keys at the top level, got {type(data).__name__}"]
        )
    problems, bad = [], set()
    for block, default in (
        ("seafloor", SeaFloorSpec.model_fields["model"].default),
        ("estimator", EKFSpec.model_fields["kind"].default),
    ):
        given = data.get(block)
        key = _UNIONS[block][1]
        if isinstance(given, dict) and key not in given:  # the default model of the block
            data = {**data, block: {key: default, **given}}
    try:
        sc = scenario_model().model_validate(data)
    except ValidationError as exc:
        sc = None
        problems, bad = validation_problems(exc.errors(include_url=False), data, source, scenario_model())
    problems.extend(f"{source}: {p}" for p in combination_problems(data, frozenset(bad)))
    if not problems:
        problems = [f"{source}: {p}" for p in _vehicle_defaults(sc, data)]
    if problems:
        raise ScenarioError(problems)
    return sc


def _vehicle_defaults(sc: Scenario, data: dict) -> list[str]:
    """The chosen vehicle model's defaults for the keys the file leaves open (``cruise_speed_mps``:
    the model's cruise speed; ``controller.beta_max_rad``: its input bound), set on the validated
    scenario; returns the problems of keys that do not fit the model."""
    from .vehicle.models import VEHICLES

    model = VEHICLES[sc.vehicle_ref.model]
    if (
        "cruise_speed_mps" not in data
        and model.cruise_speed_mps is not None
        and sc.cruise_speed_mps != model.cruise_speed_mps
    ):
        object.__setattr__(sc, "cruise_speed_mps", float(model.cruise_speed_mps))
    ctrl = data.get("controller")
    if (
        isinstance(ctrl, dict)
        and "beta_max_rad" not in ctrl
        and model.input_bound is not None
        and getattr(sc.controller, "beta_max_rad", model.input_bound) != model.input_bound
    ):
        object.__setattr__(sc.controller, "beta_max_rad", float(model.input_bound))
    if "u" not in {q.name for q in model.states} and sc.initial.surge_mps is not None:
        return [
            f"initial.surge_mps: the {model.name} model holds the surge constant at cruise_speed_mps "
            f"({sc.cruise_speed_mps:g} m/s); set cruise_speed_mps instead"
        ]
    return []


def parse_yaml(text: str, source: str):
    """The bounded safe loader (:mod:`auvsim.core.yamlsafe`) with line/column in the error message."""
    from .core import yamlsafe

    try:
        return yamlsafe.load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError([f"{source}: invalid YAML: {yamlsafe.error_text(exc, text)}"]) from None


def read_text(path: Path) -> str:
    """The file's text byte for byte (no newline translation), bounded in size."""
    from .core.yamlsafe import FileTooLarge, read_bounded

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


def load_with_origin(path: str | Path) -> Scenario:
    """Read and validate a scenario file; the scenario remembers its mapping, text and folder
    (:func:`with_origin`: relative paths in it are relative to its folder)."""
    path = Path(path)
    sc, text = load_scenario(path)
    return with_origin(sc, parse_yaml(text, str(path)), text, path.parent, str(path))


def set_dotted(data: dict, key: str, value) -> None:
    """Set ``data[a][b][c] = value`` for ``key`` "a.b.c", creating missing mappings."""
    parts = key.split(".")
    d = data
    for p in parts[:-1]:
        nxt = d.get(p)
        if nxt is None:
            nxt = d[p] = {}
        if isinstance(nxt, str) and d is data and p in SHORTHANDS:  # e.g. vehicle: default -> {file: default}
            nxt = d[p] = {SHORTHANDS[p]: nxt}
        if not isinstance(nxt, dict):
            raise ScenarioError([f"{key}: {p!r} is not a mapping in the scenario, cannot set {key}"])
        d = nxt
    d[parts[-1]] = value


def with_origin(sc: Scenario, data: dict, text: str, base_dir: Path, source: str) -> Scenario:
    """``sc``, remembering the mapping, text, folder and source name it was made from."""
    import copy

    sc._origin = (copy.deepcopy(data), text, Path(base_dir), source)
    return sc


def origin(sc: Scenario) -> tuple:
    """(data, text, base_dir, source) of a scenario; one validated elsewhere is dumped to a mapping."""
    if sc._origin is not None:
        return sc._origin
    data = sc.model_dump(mode="json", exclude_none=True)
    return data, yaml.safe_dump(data, sort_keys=False), Path("."), "<scenario>"


def _leaves(changes: dict, prefix: str = ""):
    """``(dotted key, value)`` of every leaf of ``changes``: a mapping value is merged key by key
    (``{"controller": {"horizon_steps": 12}}`` sets ``controller.horizon_steps`` and keeps the
    block's other keys); an empty mapping is set as it is."""
    for k, v in changes.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            yield from _leaves(v, key + ".")
        else:
            yield key, v


def variant(sc: Scenario, changes: dict) -> Scenario:
    """``sc`` with ``changes`` set, validated again like a sweep's case: every problem at once as a
    ``ScenarioError``. ``changes``: dotted key -> value, or nested mappings, which are merged into
    the scenario's blocks key by key."""
    import copy

    data, _text, base_dir, source = origin(sc)
    data = copy.deepcopy(data)
    problems = []
    for k, v in _leaves(changes):
        try:
            set_dotted(data, k, v)
        except ScenarioError as exc:
            problems.extend(f"{source}: {p}" for p in exc.problems)
    if problems:
        raise ScenarioError(problems)
    out = scenario_from_dict(copy.deepcopy(data), source)
    return with_origin(out, data, yaml.safe_dump(data, sort_keys=False), base_dir, source)
