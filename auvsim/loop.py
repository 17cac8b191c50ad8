"""The closed loop (algorithm 4.1): plant, sea floor, sensors, estimator and controller.

:func:`simulate` runs a :class:`~auvsim.system.System` (built by
:func:`auvsim.system.build`) and fills a preallocated :class:`Trajectory`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import interrupt as _interrupt
from .plant import ITS, IX, IZ, NZ
from .system import System
from .vehicle.state import IK, ITH, IU, IW, IQ, IXF, NX

# "sane range": beyond these the model (and any real vehicle) has left its domain
SANE = {"u_max_mps": 20.0, "w_max_mps": 20.0, "q_max_radps": 20.0, "kappa_max_m": 1e5}
STALL_SPEED_MPS = 0.05  # eq. (4) is undefined at V = 0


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
    nees: np.ndarray
    nis: np.ndarray
    sensor_names: list[str] = field(default_factory=list)
    end_reason: str = "completed"
    end_time_s: float = math.nan
    end_detail: str = ""

    @classmethod
    def allocate(cls, rows: int, n_sensors: int, sensor_names: list[str]) -> Trajectory:
        """Buffers for ``rows`` steps, NaN (or 0) until written."""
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
            nees=np.full(rows, nan),
            nis=np.full(rows, nan),
            sensor_names=sensor_names,
        )

    def trimmed(self) -> Trajectory:
        """A view of the first ``n`` rows of every array."""
        out = Trajectory(**{k: v for k, v in self.__dict__.items()})
        for k, v in self.__dict__.items():
            if isinstance(v, np.ndarray):
                setattr(out, k, v[: self.n])
        return out


def initial_plant_state(sys: System) -> np.ndarray:
    """The plant state (9,) at t = 0 from the scenario's ``initial`` block and the floor."""
    sc, fl = sys.scenario, sys.floor
    z = np.zeros(NZ)
    ini = sc.initial
    z[IU] = ini.surge_mps if ini.surge_mps is not None else sc.cruise_speed_mps
    z[IW] = ini.heave_mps
    z[IQ] = ini.pitch_rate_radps
    z[ITH] = ini.pitch_rad
    z[IK] = ini.offset_m
    z[ITS] = fl.slope0()
    z[IX] = 0.0
    z[IZ] = fl.height0() + sc.reference.altitude_m + ini.offset_m
    f = fl.f_of_position(0.0, z[IU] * math.cos(z[ITH] + z[ITS]) + z[IW] * math.sin(z[ITH] + z[ITS]))
    if f is not None:
        z[IXF] = f
    return z


def check_state(z: np.ndarray, ref_alt: float) -> tuple[str, str] | None:
    """Why a run must stop at this state, or ``None``."""
    if not np.all(np.isfinite(z)):
        return "diverged", "state is not finite"
    u, w, q, th, kap = z[IU], z[IW], z[IQ], z[ITH], z[IK]
    if abs(th) > math.pi:
        return "diverged", f"|theta| = {abs(th):.3f} rad > pi: the vehicle has flipped"
    if abs(u) > SANE["u_max_mps"] or abs(w) > SANE["w_max_mps"] or abs(q) > SANE["q_max_radps"] or abs(kap) > SANE["kappa_max_m"]:
        return "diverged", "state left the sane range " + ", ".join(f"{k}={v}" for k, v in SANE.items())
    if kap + ref_alt <= 0.0:
        return "collision", f"altitude {kap + ref_alt:.3f} m <= 0"
    if u < STALL_SPEED_MPS:
        return "stalled", f"surge speed {u:.4f} m/s < {STALL_SPEED_MPS} m/s"
    return None


PHASES = ("estimator", "linearise", "qp_build", "qp_solve_and_update", "recording", "whole_step")


_warmed: set = set()


def warm_up(sys: System, z: np.ndarray) -> None:
    """Compile the kernels of this kind of system before the timed loop (once per process and
    kind): one plant step and one EKF cycle on copies, and the controller's own ``warm_up``
    (kernels on copies of its arrays) if it has one. Nothing random is drawn and no state of
    the run is touched."""
    from .jit import COMPILED

    ctrl = sys.controller
    key = (type(ctrl).__name__, getattr(ctrl, "ltv", None), sys.plant.profiled, sys.ekf is None,
           len(sys.sensors.names))
    if not COMPILED or key in _warmed or not hasattr(ctrl, "warm_up"):
        return
    _warmed.add(key)
    sys.plant.step(z.copy(), 0.0, 0.0)
    ekf = sys.ekf
    if ekf is not None:
        x, cov = ekf.x.copy(), ekf.cov.copy()
        ekf.step_flags(0.0, sys.sensors.H @ ekf.x)
        ekf.x[:], ekf.cov[:] = x, cov
    ctrl.warm_up(z[:NX].copy())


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
    plant, sensors, ctrl, ekf = sys.plant, sys.sensors, sys.controller, sys.ekf
    noise_scale = 1.0 / math.sqrt(dt) if sys.floor.driven_by_noise else 0.0
    rng_floor = sys.rng_floor
    warm_up(sys, z)
    y = sensors.measure(z[:NX])
    truth = ekf is None
    if not truth:
        if sc.estimator.initial_estimate == "sampled":  # x_hat_0 ~ N(x_0, P_0): the Monte Carlo set-up
            ekf.x[:] = z[:NX] + np.linalg.cholesky(ekf.cov) @ sys.rng_initial.standard_normal(NX)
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
            if k > 0:
                tr.est_flags[k] = ekf.step_flags(beta, y)
            xh = ekf.x
        t_est = time.perf_counter()
        info = ctrl.step(xh)
        t_mpc = time.perf_counter()
        beta = info.beta
        tr.estimate[k] = xh
        if not truth:
            tr.covariance_diag[k] = np.diagonal(ekf.cov)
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
        if not truth:  # consistency against the true state: diagnostics, outside the timed step
            tr.nees[k] = ekf.nees(z[:NX])
            tr.nis[k] = ekf.nis[0] if k > 0 else math.nan
        if phases is not None:
            phases[k, 0] = t_est - t0
            phases[k, 1:4] = ctrl.phase_s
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
