"""Scenario -> system: every part of the closed loop built once from a validated scenario.

One seed drives every random stream through independent generators spawned from
``numpy.random.SeedSequence(seed)``: stream 0 the sea floor, stream 1 the sensors, stream 2
the EKF's sampled initial error (``estimator.initial_estimate: sampled``).
Sea floors, estimators and controllers come from their registries (:data:`auvsim.seafloor.FLOORS`,
:data:`auvsim.estimation.ESTIMATORS`, :data:`auvsim.mpc.CONTROLLERS`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core import guest
from ..core.errors import ScenarioError
from ..estimation import EstimatorContext, build_estimator
from ..mpc import CONTROLLERS, Controller, ControllerContext, build_controller
from ..scenario import Scenario
from ..seafloor import build_floor
from ..vehicle import VEHICLES, VehicleError
from ..vehicle.blame import describe
from ..vehicle.codegen import ModelCodeError
from ..vehicle.dynamics import Dynamics, trim_state_of, trimmed
from ..world.plant import make_plant
from ..world.sensors import Sensors

SEED_STREAMS = ("seafloor", "sensors", "initial_estimate")


@dataclass
class System:
    """The parts of one closed loop (algorithm 4.1), built by :func:`build`."""

    scenario: Scenario
    vehicle_text: str  # the vehicle file as read
    vehicle: object  # its parameters at the scenario's length_scale (the model's own type)
    nu_trim: float  # propeller speed at trim [rev/s] (NaN for a model without a propeller speed)
    dyn_plant: Dynamics  # the true vehicle, with the true floor's eq. (13)
    dyn_model: Dynamics  # the internal model of the MPC and the EKF
    floor: object  # auvsim.seafloor.base.SeaFloor
    plant: object  # auvsim.world.plant.Plant
    sensors: Sensors
    controller: Controller
    ekf: object | None  # the estimator (auvsim.estimation); None: the controller sees the true state
    rng_floor: np.random.Generator
    x_trim: np.ndarray
    rng_initial: np.random.Generator  # the EKF's sampled initial error


def _inputs(sc: Scenario, base_dir: Path, source: str):
    """:func:`_inputs_of`, a plug-in's broken contract named with ``source`` (exit 2)."""
    try:
        return _inputs_of(sc, base_dir, source)
    except guest.ContractError as exc:
        raise exc.named(source) from None


def _floor(sc: Scenario, base_dir: Path):
    """The sea floor; a plug-in's built behind its guard and checked (a SeaFloor whose set-up
    calls give numbers) before the run."""
    from ..seafloor import FLOORS
    from ..seafloor.base import SeaFloor

    factory = FLOORS[sc.seafloor.model].factory
    if not guest.is_guest(factory):
        return build_floor(sc.seafloor, base_dir)
    name, module = sc.seafloor.model, guest.module_of(factory)
    floor = guest.at_load(
        "seafloor", name, module, "build(spec, base_dir)", factory, sc.seafloor, base_dir, key="seafloor.model"
    )
    if not isinstance(floor, SeaFloor):
        raise guest.contract(
            "seafloor",
            name,
            module,
            "build(spec, base_dir)",
            f"built a {type(floor).__name__}; expected a subclass of auvsim.seafloor.base.SeaFloor",
            key="seafloor.model",
        )
    module = guest.module_of(type(floor)) if guest.is_guest(type(floor)) else module
    for call, fn, args in (
        ("slope0()", floor.slope0, ()),
        ("height0()", floor.height0, ()),
        ("process_std_xf(dt_s)", floor.process_std_xf, (sc.dt_s,)),
        ("initial_std_xf()", floor.initial_std_xf, ()),
    ):
        v = guest.at_load("seafloor", name, module, call, fn, *args, key="seafloor.model")
        if not guest.is_real(v):
            raise guest.contract(
                "seafloor",
                name,
                module,
                call,
                f"returned {v!r:.60} (a {type(v).__name__}); expected a real number",
                key="seafloor.model",
            )
    return floor


def _inputs_of(sc: Scenario, base_dir: Path, source: str):
    """The parts of a scenario that come from files or can fail on its values: the vehicle
    (and its file text), the sea floor, the maker of the vehicle's dynamics ``(tau_f, sigma_f) ->
    dynamics`` and the operating point; raises ``ScenarioError``."""
    ref = sc.vehicle_ref
    model = VEHICLES[ref.model]
    where = f"model {model.name!r}, " + ("its default parameters" if ref.file == "default" else ref.file)
    try:
        with np.errstate(
            over="raise", invalid="raise"
        ):  # 1e308 entries: an error naming the file, not an overflow later
            vp, vtext = model.load(ref.file, base_dir)  # a plug-in's failure: named with its line (blame.describe)
            vp = model.scale(vp, ref.length_scale)
    except VehicleError as exc:
        raise ScenarioError([f"{source}: vehicle: {p}" for p in exc.problems]) from None
    except Exception as exc:  # noqa: BLE001 - a model's own code failing is bad input naming its line
        said = None if isinstance(exc, (ArithmeticError, np.linalg.LinAlgError)) else describe(exc, model, "its load")
        if said:
            raise ScenarioError(
                [f"{source}: vehicle: {'' if ref.file == 'default' else ref.file + ': '}{said}"]
            ) from None
        if not isinstance(exc, (ArithmeticError, ValueError, np.linalg.LinAlgError)):
            raise
        raise ScenarioError([f"{source}: vehicle: {ref.file}: values too large or degenerate to use ({exc})"]) from None
    try:
        with np.errstate(over="raise", invalid="raise"):
            floor = _floor(sc, base_dir)
    except ScenarioError as exc:
        raise ScenarioError([f"{source}: {p}" for p in exc.problems]) from None
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        raise ScenarioError(
            [
                f"{source}: seafloor: {getattr(sc.seafloor, 'csv', None) or sc.seafloor.model}: "
                f"values too large or degenerate to use ({exc})"
            ]
        ) from None
    u0 = sc.cruise_speed_mps
    if model.rates is None:
        raise ScenarioError(
            [
                f"{source}: vehicle.model: the {model.name} model declares no equations of motion "
                "(its VehicleModel has no rates)"
            ]
        )
    constants = {"u": u0, "w": 0.0, "q": 0.0}  # the values of the roles a model holds constant
    try:
        with np.errstate(over="raise", invalid="raise"):
            vp = trimmed(model, vp, u0)
    except ModelCodeError as exc:
        raise ScenarioError([f"{source}: vehicle: {exc}"]) from None
    except (ArithmeticError, ValueError) as exc:
        scale = "" if ref.length_scale == 1.0 else f" (the vehicle at vehicle.length_scale {ref.length_scale:g})"
        raise ScenarioError([f"{source}: cruise_speed_mps: {exc}{scale}"]) from None
    except Exception as exc:  # a plug-in's trim: named; auvsim's own failures stay internal errors
        if model.trim is None or not guest.is_guest(model.trim):
            raise
        raise guest.contract(
            "vehicle",
            model.name,
            guest.module_of(model.trim),
            "trim(p, cruise_speed_mps, surge_rate)",
            guest.raised(exc),
            key="vehicle.model",
        ) from None

    def make(tau_f, sigma_f):
        return Dynamics(model, vp, constants, tau_f, sigma_f)

    trim_what = (
        f"u = {u0:g} m/s, w = q = beta = 0"
        if model.trim is not None
        else f"u = {u0:g} m/s, every other state and the input 0"
    )
    try:
        probe = make(math.inf, 0.0)
        x_trim = trim_state_of(probe, u0)
        with np.errstate(over="raise", invalid="raise"):
            off = probe.trim_residual(x_trim)
    except ModelCodeError as exc:
        raise ScenarioError([f"{source}: vehicle: {exc}"]) from None
    except (ArithmeticError, ValueError, np.linalg.LinAlgError, RuntimeError) as exc:
        raise ScenarioError(
            [f"{source}: vehicle: {where}: its equations cannot be evaluated at the trim ({exc})"]
        ) from None
    if off:
        raise ScenarioError(
            [
                f"{source}: vehicle: {where}: the trim ({trim_what}) "
                f"is not an equilibrium ({off}); eq. (25) linearises there"
            ]
        )
    why = CONTROLLERS[sc.controller.model].available(sc.controller)
    if why:
        key, why = why if isinstance(why, tuple) else ("model", why)
        raise ScenarioError([f"{source}: controller.{key}: {why}"])
    return vp, vtext, floor, make, x_trim, probe.nu


def check(sc: Scenario, base_dir: Path | str = ".", source: str = "<scenario>") -> None:
    """Everything :func:`build` would refuse, without building the loop (vehicle file, floor
    profile, trim, the controller's requirements); raises ``ScenarioError``."""
    _inputs(sc, Path(base_dir), source)


def _controller(sc: Scenario, ctx: ControllerContext):
    """The controller; a plug-in's built behind its guard, checked, and stepped through
    :class:`auvsim.core.guest.GuardedController`."""
    factory = CONTROLLERS[sc.controller.model].factory
    if not guest.is_guest(factory):
        return build_controller(sc.controller, ctx)
    name, module = sc.controller.model, guest.module_of(factory)
    ctx = dataclasses.replace(ctx, x_trim=guest.read_only(ctx.x_trim))  # the trim is the loop's, not the guest's
    ctrl = guest.at_load(
        "controller", name, module, "factory(spec, ctx)", factory, sc.controller, ctx, key="controller.model"
    )
    guest.check_controller(ctrl, name, module)
    return guest.GuardedController(ctrl, name, module)


def _estimator(sc: Scenario, ctx: EstimatorContext, nx: int):
    """The estimator; a plug-in's built behind its guard, checked, and stepped through
    :class:`auvsim.core.guest.GuardedEstimator`."""
    from ..estimation import ESTIMATORS

    factory = ESTIMATORS[sc.estimator.kind].factory
    if not guest.is_guest(factory):
        return build_estimator(sc.estimator, ctx)
    name, module = sc.estimator.kind, guest.module_of(factory)
    ctx = dataclasses.replace(ctx, x_trim=guest.read_only(ctx.x_trim))
    est = guest.at_load(
        "estimator", name, module, "factory(spec, ctx)", factory, sc.estimator, ctx, key="estimator.kind"
    )
    if est is None:  # the true state
        return None
    guest.check_estimator(est, nx, name, module)
    return guest.GuardedEstimator(est, name, module)


def build(sc: Scenario, base_dir: Path | str = ".", source: str = "<scenario>") -> System:
    """Build every part of the loop from a validated scenario (may raise ``ScenarioError``
    naming ``source`` and the key)."""
    vp, vtext, floor, make, x_trim, nu = _inputs(sc, Path(base_dir), source)
    ss_floor, ss_sens, ss_init = np.random.SeedSequence(sc.seed).spawn(len(SEED_STREAMS))
    sigma = floor.sigma_radps if floor.driven_by_noise else 0.0
    dyn_plant = make(floor.tau_s, sigma)
    # the internal model (MPC and EKF) always uses eq. (13) with the scenario's tau_s
    dyn_model = make(sc.seafloor.tau_s, 0.0)
    plant = make_plant(dyn_plant, floor, sc.dt_s, sc.simulation.substeps)
    sensors = Sensors(sc.sensors, np.random.default_rng(ss_sens), dyn_model.nx)
    try:
        controller = _controller(sc, ControllerContext(dyn_model, sc.dt_s, x_trim, sc.reference.altitude_m))
        ekf = _estimator(sc, EstimatorContext(sc, dyn_model, sensors, x_trim, floor), dyn_model.nx)
    except guest.ContractError as exc:
        raise exc.named(source) from None
    return System(
        sc,
        vtext,
        vp,
        nu,
        dyn_plant,
        dyn_model,
        floor,
        plant,
        sensors,
        controller,
        ekf,
        np.random.default_rng(ss_floor),
        x_trim,
        np.random.default_rng(ss_init),
    )
