"""The closed loop (algorithm 4.1): plant, sea floor, sensors, estimator and MPC.

``build(scenario)`` turns a validated scenario into its parts; ``simulate``
runs them and fills a preallocated :class:`Trajectory`. One seed drives every
random stream through independent generators spawned from
``numpy.random.SeedSequence(seed)``: stream 0 the sea floor, stream 1 the sensors.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import interrupt as _interrupt
from .ekf import EKF
from .mpc import MPC
from .plant import ITS, IX, IZ, NZ, Plant
from .scenario import Scenario, ScenarioError
from .seafloor import FilteredNoiseFloor, FlatFloor, SinusoidFloor, TableFloor, read_profile_csv
from .sensors import Sensors
from .vehicle import IK, ITH, IU, NX, Dynamics, VehicleError, load_vehicle, trim_propeller, trim_state

SEED_STREAMS = ("seafloor", "sensors")
# "sane range": beyond these the model (and any real vehicle) has left its domain
SANE = {"u_max_mps": 20.0, "w_max_mps": 20.0, "q_max_radps": 20.0, "kappa_max_m": 1e5}
STALL_SPEED_MPS = 0.05  # eq. (4) is undefined at V = 0


@dataclass
class System:
    scenario: Scenario
    vehicle_text: str
    nu_trim: float
    dyn_plant: Dynamics
    dyn_model: Dynamics
    floor: object
    plant: Plant
    sensors: Sensors
    mpc: MPC
    ekf: EKF | None
    rng_floor: np.random.Generator
    x_trim: np.ndarray


@dataclass
class Trajectory:
    """Time-major records of one run; ``n`` rows are valid after :func:`simulate`."""

    n: int
    time_s: np.ndarray
    state: np.ndarray
    position_m: np.ndarray
    floor_angle_rad: np.ndarray
    estimate: np.ndarray
    covariance_diag: np.ndarray
    measurement: np.ndarray
    beta_rad: np.ndarray
    input_weight: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    solve_time_s: np.ndarray
    step_time_s: np.ndarray
    slack: np.ndarray
    est_flags: np.ndarray
    sensor_names: list[str] = field(default_factory=list)
    end_reason: str = "completed"
    end_time_s: float = math.nan
    end_detail: str = ""

    @classmethod
    def allocate(cls, rows: int, n_sensors: int, sensor_names: list[str]) -> Trajectory:
        nan = math.nan
        return cls(
            n=0,
            time_s=np.zeros(rows),
            state=np.full((rows, NX), nan),
            position_m=np.full((rows, 2), nan),
            floor_angle_rad=np.full(rows, nan),
            estimate=np.full((rows, NX), nan),
            covariance_diag=np.full((rows, NX), nan),
            measurement=np.full((rows, n_sensors), nan),
            beta_rad=np.full(rows, nan),
            input_weight=np.full(rows, nan),
            status=np.zeros(rows, dtype=np.int16),
            iterations=np.zeros(rows, dtype=np.int32),
            solve_time_s=np.full(rows, nan),
            step_time_s=np.full(rows, nan),
            slack=np.full((rows, 2), nan),
            est_flags=np.zeros(rows, dtype=np.int8),
            sensor_names=sensor_names,
        )

    def trimmed(self) -> Trajectory:
        """A view of the first ``n`` rows of every array."""
        out = Trajectory(**{k: v for k, v in self.__dict__.items()})
        for k, v in self.__dict__.items():
            if isinstance(v, np.ndarray):
                setattr(out, k, v[: self.n])
        return out


def _floor(spec, base_dir: Path):
    if spec.model == "flat":
        return FlatFloor()
    if spec.model == "filtered_noise":
        return FilteredNoiseFloor(tau_s=spec.tau_s, sigma_radps=spec.sigma_radps)
    if spec.sinusoid is not None:
        return SinusoidFloor(spec.sinusoid.amplitude_m, spec.sinusoid.wavelength_m)
    path = Path(spec.csv)
    if not path.is_absolute():
        path = base_dir / path
    try:
        d, h = read_profile_csv(path)
    except OSError as exc:
        raise ScenarioError([f"seafloor.csv: cannot read {path} ({exc.strerror or exc})"]) from None
    except ValueError as exc:
        raise ScenarioError([f"seafloor.csv: {path}: {exc}"]) from None
    return TableFloor(d, h)


def build(sc: Scenario, base_dir: Path | str = ".", source: str = "<scenario>") -> System:
    """Build every part of the loop from a validated scenario (may raise ``ScenarioError``)."""
    base_dir = Path(base_dir)
    try:
        vp, vtext = load_vehicle(sc.vehicle, base_dir)
    except VehicleError as exc:
        raise ScenarioError([f"{source}: vehicle: {p}" for p in exc.problems]) from None
    try:
        floor = _floor(sc.seafloor, base_dir)
    except ScenarioError as exc:
        raise ScenarioError([f"{source}: {p}" for p in exc.problems]) from None
    try:
        nu = trim_propeller(vp, sc.cruise_speed_mps)
    except ValueError as exc:
        raise ScenarioError([f"{source}: cruise_speed_mps: {exc}"]) from None
    ss_floor, ss_sens = np.random.SeedSequence(sc.seed).spawn(len(SEED_STREAMS))
    sigma = floor.sigma_radps if floor.driven_by_noise else 0.0
    dyn_plant = Dynamics(vp, nu, tau_f=floor.tau_s, sigma_f=sigma)
    # the internal model (MPC and EKF) always uses eq. (13) with the scenario's tau_s
    dyn_model = Dynamics(vp, nu, tau_f=sc.seafloor.tau_s, sigma_f=0.0)
    x_trim = trim_state(sc.cruise_speed_mps)
    plant = Plant(dyn_plant, floor, sc.dt_s, sc.simulation.substeps)
    sensors = Sensors(sc.sensors, np.random.default_rng(ss_sens))
    if sc.controller.model == "nmpc":
        from .mpc.nmpc import NMPC, have_casadi

        if not have_casadi():
            raise ScenarioError([f"{source}: controller.model: 'nmpc' needs CasADi, which is not installed; "
                                 "pip install 'auvsim[nmpc]'"])
        mpc = NMPC(dyn_model, sc.controller, sc.dt_s, x_trim, sc.reference.altitude_m)
    else:
        mpc = MPC(dyn_model, sc.controller, sc.dt_s, x_trim, sc.reference.altitude_m)
    ekf = None
    if sc.estimator.kind == "ekf":
        ekf = _make_ekf(sc, dyn_model, sensors, x_trim)
    return System(sc, vtext, nu, dyn_plant, dyn_model, floor, plant, sensors, mpc, ekf,
                  np.random.default_rng(ss_floor), x_trim)


def _make_ekf(sc: Scenario, dyn: Dynamics, sensors: Sensors, x_trim: np.ndarray) -> EKF:
    h = sc.dt_s
    ps, is_ = sc.estimator.process_std, sc.estimator.initial_std
    fl = sc.seafloor
    if ps.x_f is not None:
        xf_proc = ps.x_f
    elif fl.model == "filtered_noise":
        xf_proc = max(fl.sigma_radps * math.sqrt(2.0 * h / fl.tau_s), 1e-7)
    elif fl.model == "profile":
        xf_proc = 1e-4
    else:
        xf_proc = 1e-6
    Qn = np.diag(np.array([ps.u, ps.w, ps.q, ps.theta, ps.kappa, xf_proc]) ** 2)
    k0 = is_.kappa if is_.kappa is not None else sc.sensors.altitude.std_m
    xf0 = is_.x_f if is_.x_f is not None else (fl.sigma_radps if fl.model == "filtered_noise" else 1e-3)
    P0 = np.diag(np.maximum(np.array([is_.u, is_.w, is_.q, is_.theta, k0, xf0]), 1e-9) ** 2)
    ekf = EKF.for_vehicle(dyn, h, H=sensors.H, R=sensors.R, Qn=Qn, x0=x_trim, P0=P0)
    if sc.estimator.gate_probability is not None:
        from scipy.stats import chi2

        ekf.gate = float(chi2.ppf(sc.estimator.gate_probability, len(sensors.names)))
    return ekf


def initial_plant_state(sys: System) -> np.ndarray:
    sc, fl = sys.scenario, sys.floor
    z = np.zeros(NZ)
    ini = sc.initial
    z[0] = ini.surge_mps if ini.surge_mps is not None else sc.cruise_speed_mps
    z[1] = ini.heave_mps
    z[2] = ini.pitch_rate_radps
    z[3] = ini.pitch_rad
    z[IK] = ini.offset_m
    z[ITS] = fl.slope0()
    z[IX] = 0.0
    z[IZ] = fl.height0() + sc.reference.altitude_m + ini.offset_m
    f = fl.f_of_position(0.0, z[0] * math.cos(z[3] + z[ITS]) + z[1] * math.sin(z[3] + z[ITS]))
    if f is not None:
        z[5] = f
    return z


def check_state(z: np.ndarray, ref_alt: float) -> tuple[str, str] | None:
    """Why a run must stop at this state, or ``None``."""
    if not np.all(np.isfinite(z)):
        return "diverged", "state is not finite"
    u, w, q, th, kap = z[0], z[1], z[2], z[3], z[4]
    if abs(th) > math.pi:
        return "diverged", f"|theta| = {abs(th):.3f} rad > pi: the vehicle has flipped"
    if abs(u) > SANE["u_max_mps"] or abs(w) > SANE["w_max_mps"] or abs(q) > SANE["q_max_radps"] or abs(kap) > SANE["kappa_max_m"]:
        return "diverged", "state left the sane range " + ", ".join(f"{k}={v}" for k, v in SANE.items())
    if kap + ref_alt <= 0.0:
        return "collision", f"altitude {kap + ref_alt:.3f} m <= 0"
    if u < STALL_SPEED_MPS:
        return "stalled", f"surge speed {u:.4f} m/s < {STALL_SPEED_MPS} m/s"
    return None


# estimate/flags bits: what the estimator did at a step
FLAG_GATED, FLAG_NOT_FINITE, FLAG_REPAIRED = 1, 2, 4
ESTIMATOR_FLAG_OF_CODE = {1: FLAG_GATED, 2: FLAG_NOT_FINITE, 3: FLAG_REPAIRED}
ESTIMATOR_FLAGS = {FLAG_GATED: "measurement rejected by the innovation gate",
                   FLAG_NOT_FINITE: "measurement not finite, rejected",
                   FLAG_REPAIRED: "covariance repaired (not positive definite)"}

PHASES = ("estimator", "linearise", "qp_build", "qp_solve_and_update", "recording", "whole_step")


_warmed: set = set()


def _warm_up(sys: System, z: np.ndarray) -> None:
    """Compile the numba kernels before the timed loop (once per process and kind of
    controller): one plant step and one EKF update on copies, one step of a throwaway
    controller. Nothing random is drawn and no state of the run is touched."""
    from . import kernels
    from .mpc import MPC

    key = (type(sys.mpc).__name__, sys.mpc.ltv if isinstance(sys.mpc, MPC) else None, sys.plant.kind,
           sys.ekf is None, len(sys.sensors.names))
    if not kernels.COMPILED or key in _warmed or not isinstance(sys.mpc, MPC):
        return
    _warmed.add(key)
    sys.plant.step(z.copy(), 0.0, 0.0)
    ekf = sys.ekf
    if ekf is not None:
        x, P = ekf.x.copy(), ekf.P.copy()
        ekf.predict(0.0)
        ekf.check()
        ekf.update(sys.sensors.H @ ekf.x)
        ekf.x[:], ekf.P[:] = x, P
    # a throwaway controller: the real one (and its PIQP solver) must see only the real steps
    sc = sys.scenario
    MPC(sys.dyn_model, sc.controller, sc.dt_s, sys.x_trim, sc.reference.altitude_m).step(z[:NX].copy())


def simulate(sys: System, progress=None, progress_every: int = 100, phases: np.ndarray | None = None) -> Trajectory:
    """Run the closed loop for the scenario's duration (or until it must stop).

    ``phases`` (n_steps, 6), if given, receives the wall time of each phase of each
    control step (see ``PHASES``; the PIQP solve alone is in the trajectory)."""
    sc = sys.scenario
    n = sc.n_steps
    dt = sc.dt_s
    ref = sc.reference.altitude_m
    tr = Trajectory.allocate(n, len(sys.sensors.names), list(sys.sensors.names))
    z = initial_plant_state(sys)
    plant, sensors, mpc, ekf = sys.plant, sys.sensors, sys.mpc, sys.ekf
    noise_scale = 1.0 / math.sqrt(dt) if sys.floor.driven_by_noise else 0.0
    rng_floor = sys.rng_floor
    _warm_up(sys, z)
    y = sensors.measure(z[:NX])
    truth = ekf is None
    if not truth:
        ekf.x[IK] = y[sensors.names.index("altitude")]  # start from the first altitude measurement
    beta = 0.0
    tr.end_reason = "completed"
    tr.end_time_s = n * dt
    for k in range(n):
        tr.n = k + 1
        tr.time_s[k] = k * dt
        tr.state[k] = z[:NX]
        tr.position_m[k, 0] = z[IX]
        tr.position_m[k, 1] = z[IZ]
        tr.floor_angle_rad[k] = z[ITS]
        tr.measurement[k] = y
        stop = check_state(z, ref)
        if stop is not None:
            tr.end_reason, tr.end_detail = stop
            tr.end_time_s = k * dt
            break
        t0 = time.perf_counter()
        if truth:
            xh = z[:NX]
        else:
            flags = 0
            if k > 0:
                ekf.predict(beta)
                if ekf.check():
                    flags |= FLAG_REPAIRED
                code = ekf.update(y)
                if code:
                    flags |= ESTIMATOR_FLAG_OF_CODE[code]
            tr.est_flags[k] = flags
            xh = ekf.x
        t_est = time.perf_counter()
        info = mpc.step(xh)
        t_mpc = time.perf_counter()
        beta = info.beta
        tr.estimate[k] = xh
        if not truth:
            tr.covariance_diag[k] = np.diagonal(ekf.P)
        else:
            tr.covariance_diag[k] = 0.0
        tr.beta_rad[k] = beta
        tr.input_weight[k] = info.weight
        tr.status[k] = info.status
        tr.iterations[k] = info.iterations
        tr.solve_time_s[k] = info.solve_time_s
        tr.slack[k, 0] = info.slack_pitch
        tr.slack[k, 1] = info.slack_altitude
        t1 = time.perf_counter()
        tr.step_time_s[k] = t1 - t0
        if phases is not None:
            phases[k, 0] = t_est - t0
            phases[k, 1:4] = mpc.phase_s
            phases[k, 4] = t1 - t_mpc
            phases[k, 5] = t1 - t0
        xi = rng_floor.standard_normal() * noise_scale if noise_scale else 0.0
        plant.step(z, beta, xi)
        y = sensors.measure(z[:NX])
        if _interrupt.requested():
            raise KeyboardInterrupt
        if progress is not None and (k + 1) % progress_every == 0:
            progress(k + 1, n)
    if progress is not None:
        progress(n, n)
    return tr.trimmed()
