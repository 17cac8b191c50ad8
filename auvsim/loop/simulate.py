"""The closed loop (algorithm 4.1): plant, sea floor, sensors, estimator and controller.

:func:`simulate` runs a :class:`~auvsim.loop.system.System` (built by
:func:`auvsim.loop.system.build`) and fills a preallocated :class:`Trajectory`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core import interrupt as _interrupt
from .between_steps import SANE, STALL_SPEED_MPS, Between, applies
from ..world.plant import ITS, IX, IZ, NZ
from ..core.jit import Arena
from .system import System
from ..vehicle.state import IK, ITH, IU, IW, IQ, IXF, NX

# "sane range": beyond these the model (and any real vehicle) has left its domain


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
    arena: Arena | None = None  # the float arrays are views of its buffer (auvsim.loop.control_step writes rows)

    @classmethod
    def allocate(cls, rows: int, n_sensors: int, sensor_names: list[str]) -> Trajectory:
        """Buffers for ``rows`` steps, NaN (or 0) until written."""
        floats = {"time_s": (rows,), "state": (rows, NX), "position_m": (rows, 2), "floor_angle_rad": (rows,),
                  "estimate": (rows, NX), "covariance_diag": (rows, NX), "measurement": (rows, n_sensors),
                  "beta_rad": (rows,), "input_weight": (rows,), "solve_time_s": (rows,), "step_time_s": (rows,),
                  "slack": (rows, 2), "nees": (rows,), "nis": (rows,)}
        arena = Arena(floats)
        arena.buf[:] = math.nan
        arena["time_s"][:] = 0.0
        return cls(n=0, status=np.zeros(rows, dtype=np.int16), iterations=np.zeros(rows, dtype=np.int32),
                   est_flags=np.zeros(rows, dtype=np.int8), sensor_names=sensor_names, arena=arena,
                   **{k: arena[k] for k in floats})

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


def warm_up(sys: System, z: np.ndarray, fused=None) -> None:
    """Compile the kernels of this kind of system before the timed loop (once per process and
    kind): one plant step and one EKF cycle on copies, the controller's own ``warm_up``
    (kernels on copies of its arrays) if it has one, and the fused step's. Nothing random is
    drawn and no state of the run is touched."""
    from ..core.jit import COMPILED

    ctrl = sys.controller
    key = (type(ctrl).__name__, getattr(ctrl, "ltv", None), sys.plant.profiled, sys.ekf is None,
           len(sys.sensors.names), fused is None)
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
    if fused is not None:
        fused.warm_up(np.zeros(len(sys.sensors.names)))


def _separate_step(k, beta, y, z, tr, ctrl, ekf, t0, phases):
    """Control step ``k`` as separate phases (``ekf.step_flags``, ``ctrl.step``) with row ``k``
    of the trajectory; returns the input and the end time of the step."""
    if ekf is None:
        xh = z[:NX]
    else:
        if k > 0:
            tr.est_flags[k] = ekf.step_flags(beta, y)
        xh = ekf.x
    t_est = time.perf_counter()
    info = ctrl.step(xh)
    t_mpc = time.perf_counter()
    tr.estimate[k] = xh
    tr.covariance_diag[k] = 0.0 if ekf is None else np.diagonal(ekf.cov)
    tr.beta_rad[k] = info.beta
    tr.input_weight[k] = info.weight
    tr.status[k] = info.status
    tr.iterations[k] = info.iterations
    tr.solve_time_s[k] = info.solve_time_s
    tr.slack[k, 0] = info.slack_pitch
    tr.slack[k, 1] = info.slack_altitude
    t1 = time.perf_counter()
    if phases is not None:
        phases[k, 0] = t_est - t0
        phases[k, 1:4] = ctrl.phase_s
        phases[k, 4] = t1 - t_mpc
    return info.beta, t1


def simulate(sys: System, progress=None, progress_every: int = 100, phases: np.ndarray | None = None) -> Trajectory:
    """Run the closed loop for the scenario's duration (or until it must stop).

    ``phases`` (n_steps, 6), if given, receives the wall time of each phase of each
    control step (see ``PHASES``; the PIQP solve alone is in the trajectory). The step is
    :class:`auvsim.loop.control_step.FusedStep` where it applies (:func:`auvsim.loop.control_step.fusable`): then
    its call before the QP is in ``qp_build`` (``estimator`` and ``linearise`` are NaN), the
    QP solver call in ``qp_solve_and_update``, its call after the QP in ``recording``."""
    sc = sys.scenario
    n = sc.n_steps
    dt = sc.dt_s
    ref = sc.reference.altitude_m
    tr = Trajectory.allocate(n, len(sys.sensors.names), list(sys.sensors.names))
    z = initial_plant_state(sys)
    plant, sensors, ctrl, ekf = sys.plant, sys.sensors, sys.controller, sys.ekf
    noise_scale = 1.0 / math.sqrt(dt) if sys.floor.driven_by_noise else 0.0
    rng_floor = sys.rng_floor
    truth = ekf is None
    from .control_step import FusedStep, fusable  # loads the controllers' solvers: here, not at import

    fused = FusedStep(ctrl, ekf, z[:NX] if truth else ekf.x, tr) if fusable(ctrl, ekf) else None
    warm_up(sys, z, fused)
    between = Between(sys, n + 1, noise_scale) if applies(sys) else None
    y = sensors.measure(z[:NX]) if between is None else between.first_measurement(z)
    if not truth:
        if sc.estimator.initial_estimate == "sampled":  # x_hat_0 ~ N(x_0, P_0): the Monte Carlo set-up
            ekf.x[:] = z[:NX] + np.linalg.cholesky(ekf.cov) @ sys.rng_initial.standard_normal(NX)
        ekf.x[IK] = y[sensors.names.index("altitude")]  # start from the first altitude measurement
    beta = 0.0
    tr.end_reason = "completed"
    tr.end_time_s = n * dt
    for k in range(n):
        tr.n = k + 1
        if between is not None:
            stop = None if between.record_ok(k, dt, z, y, tr, ref) else check_state(z, ref)
        else:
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
        if fused is not None:
            beta = fused.step(k, beta, y)
            t1 = time.perf_counter()
            if phases is not None:
                phases[k, :2] = math.nan
                phases[k, 2:5] = fused.phase_s
        else:
            beta, t1 = _separate_step(k, beta, y, z, tr, ctrl, ekf, t0, phases)
        tr.step_time_s[k] = t1 - t0
        if phases is not None:
            phases[k, 5] = t1 - t0
        # the NEES (of the state before the plant's step), the plant with its floor noise, the next measurement
        if between is not None:  # compiled
            e = between.advance(k, z, beta)
        else:
            e = math.nan if truth else ekf.nees(z[:NX])
            xi = rng_floor.standard_normal() * noise_scale if noise_scale else 0.0
            plant.step(z, beta, xi)
            y = sensors.measure(z[:NX])
        if not truth:  # consistency against the true state: diagnostics, outside the timed step
            tr.nees[k] = e
            tr.nis[k] = ekf.nis[0] if k > 0 else math.nan
        if _interrupt.requested():
            raise KeyboardInterrupt
        if progress is not None and (k + 1) % progress_every == 0:
            progress(k + 1, n)
    if progress is not None:
        progress(n, n)
    return tr.trimmed()
