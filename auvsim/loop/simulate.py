"""The closed loop (algorithm 4.1): plant, sea floor, sensors, estimator and controller.

:func:`simulate` runs a :class:`~auvsim.loop.system.System` (built by
:func:`auvsim.loop.system.build`) and fills a preallocated :class:`Trajectory`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..core import guest as _guest
from ..core import interrupt as _interrupt
from ..mpc.base import Status
from ..vehicle.state import IK, IQ, ITH, IU, IW, IXF
from . import faults as _faults
from . import records
from .between_steps import LIMITS, SANE, STALL_SPEED_MPS, Between, record_and_check, state_records
from .system import System


class Trajectory:
    """Time-major records of one run: one array per record of :data:`auvsim.loop.records.RECORDS`,
    as the attribute of its name (``tr.state``, ``tr.beta_rad``, ...); ``n`` rows are valid
    after :func:`simulate`. The float records are views of :attr:`arena`'s buffer (the compiled
    writers reach them by name through its slot table)."""

    def __init__(
        self,
        n: int,
        arrays: dict,
        sensor_names: list[str],
        arena=None,
        end_reason: str = "completed",
        end_time_s: float = math.nan,
        end_detail: str = "",
        state_names=records.PAPER_STATE_NAMES,
        state_units=records.PAPER_STATE_UNITS,
    ):
        self.__dict__.update(arrays)
        self.n, self.sensor_names, self.arena = n, sensor_names, arena
        self.state_names, self.state_units = tuple(state_names), tuple(state_units)
        self.noise_states: tuple[str, ...] = ()  # the states of nees_noise_states (the estimator's)
        self.predictions: dict | None = None  # output.predictions: {"beta_rad": (n, N), "state": (n, N, nx)}
        self.end_reason, self.end_time_s, self.end_detail = end_reason, end_time_s, end_detail

    @classmethod
    def allocate(
        cls,
        rows: int,
        sensor_names: list[str],
        state_names=records.PAPER_STATE_NAMES,
        state_units=records.PAPER_STATE_UNITS,
    ) -> Trajectory:
        """Buffers for ``rows`` steps, NaN (or 0) until written (:func:`auvsim.loop.records.allocate`)."""
        arrays, arena = records.allocate(rows, sensor_names, len(state_names))
        return cls(0, arrays, list(sensor_names), arena, state_names=state_names, state_units=state_units)

    def arrays(self) -> dict:
        """The record arrays by name."""
        return {r.name: getattr(self, r.name) for r in records.RECORDS}

    def trimmed(self) -> Trajectory:
        """A view of the first ``n`` rows of every record."""
        t = Trajectory(
            self.n,
            {k: v[: self.n] for k, v in self.arrays().items()},
            self.sensor_names,
            self.arena,
            self.end_reason,
            self.end_time_s,
            self.end_detail,
            self.state_names,
            self.state_units,
        )
        t.noise_states = self.noise_states
        t.predictions = None if self.predictions is None else {k: v[: self.n] for k, v in self.predictions.items()}
        return t


def initial_plant_state(sys: System) -> np.ndarray:
    """The plant state (nx + 3,) at t = 0 from the scenario's ``initial`` block and the floor: the
    vehicle's state (its further states, actuators, at 0), then X, Z (up) and theta*."""
    sc, fl = sys.scenario, sys.floor
    nx = sys.dyn_plant.nx
    IX, IZ, ITS = nx, nx + 1, nx + 2
    z = np.zeros(nx + 3)
    ini = sc.initial
    z[IU] = (
        ini.surge_mps
        if ini.surge_mps is not None and "u" not in getattr(sys.dyn_plant, "constants", {})
        else sys.x_trim[IU]
    )
    z[IW] = ini.heave_mps
    z[IQ] = ini.pitch_rate_radps
    z[ITH] = ini.pitch_rad
    z[IK] = ini.offset_m
    z[ITS] = fl.slope0()
    fa = getattr(sys.dyn_plant, "floor_angle_index", None)
    if fa is not None:  # a composed model that carries the floor angle as a state (auvsim.vehicle.composed)
        z[fa] = z[ITS]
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
    if (
        abs(u) > SANE["u_max_mps"]
        or abs(w) > SANE["w_max_mps"]
        or abs(q) > SANE["q_max_radps"]
        or abs(kap) > SANE["kappa_max_m"]
    ):
        return "diverged", "state left the sane range " + ", ".join(f"{k}={v}" for k, v in SANE.items())
    if kap + ref_alt <= 0.0:
        return "collision", f"altitude {kap + ref_alt:.3f} m <= 0"
    if u < STALL_SPEED_MPS:
        return "stalled", f"surge speed {u:.4f} m/s < {STALL_SPEED_MPS} m/s"
    return None


SOLVED = int(Status.SOLVED)
PHASES = ("estimator", "linearise", "qp_build", "qp_solve_and_update", "recording", "whole_step")


_warmed: set = set()


def compiled_form(part):
    """The compiled form a controller or an estimator declares (its ``compiled()``), or None."""
    declare = getattr(part, "compiled", None)
    return None if declare is None else declare()


def warm_up(sys: System, z: np.ndarray, fused, srec: tuple, crec: tuple) -> None:
    """Compile the kernels of this kind of system before the timed loop (once per process and
    kind): one plant step on a copy, the estimator's and the controller's own ``warm_up``
    (kernels on copies of their arrays) where they have one, the fused step's, and the record
    writers on copies. Nothing random is drawn and no state of the run is touched."""
    from ..core.jit import COMPILED
    from .control_step import OUTCOME, record_control

    ctrl, ekf = sys.controller, sys.ekf
    key = (
        type(ctrl).__name__,
        getattr(ctrl, "ltv", None),
        type(ekf).__name__,
        sys.plant.profiled,
        len(sys.sensors.names),
        fused is None,
    )
    if not COMPILED or key in _warmed:
        return
    _warmed.add(key)
    sys.plant.step(z.copy(), 0.0, 0.0)
    y = np.zeros(len(sys.sensors.names))
    if ekf is not None and hasattr(ekf, "warm_up"):
        ekf.warm_up(sys.sensors.H @ ekf.x)
    if hasattr(ctrl, "warm_up"):
        ctrl.warm_up(z[: sys.x_trim.size].copy())
    if fused is not None:
        fused.warm_up(y)
    tb, ts = srec
    record_and_check(0, 0.0, z.copy(), y, (tb.copy(), ts), 0.0, LIMITS)
    tb, ts, st, it = crec
    record_control(
        0, z[: sys.x_trim.size].copy(), np.zeros((0, 0)), np.zeros(len(OUTCOME)), (tb.copy(), ts, st.copy(), it.copy())
    )


def _separate_step(k, beta, y, z, tr, ctrl, ekf, rec, t0, phases, faults):
    """Control step ``k`` as separate phases (the estimator's ``step_flags``, the controller's
    ``step``) with row ``k`` of the trajectory (``rec``: the recording's kernel and arrays);
    returns the input and the end time of the step."""
    if ekf is None:
        xh = z[: tr.state.shape[1]]
    else:
        if k > 0:
            hook = faults.covariance
            tr.est_flags[k] = (
                ekf.step_flags(beta, y)
                if hook is None
                else ekf.step_flags(beta, y, after_predict=lambda cov: hook(k - 1, cov))
            )
        xh = ekf.x
    t_est = time.perf_counter()
    info = ctrl.step(xh)
    t_mpc = time.perf_counter()
    record_info, crec, out, no_cov = rec
    record_info(k, xh, no_cov if ekf is None else ekf.cov, info, out, crec)
    t1 = time.perf_counter()
    if phases is not None:
        phases[k, 0] = t_est - t0
        phases[k, 1:4] = ctrl.phase_s
        phases[k, 4] = t1 - t_mpc
    return info.beta, t1


class Decided:
    """``simulation.stop_when_decided``: a run has converged once the tracking error (of the true
    state) has stayed within ``metrics.settle_band_m`` for ``metrics.hold_s`` since it last left the
    band, and (given ``smooth``) its input is smooth as the verdict judges it, over its last 20 s so
    far; the verdict rule (:func:`auvsim.results.metrics.summarise`: within the band from the
    settling time to the end, settled ``hold_s`` before the end, "oscillating" by the input over the
    last 20 s) then calls the run up to here converged. ``smooth(tr, k)`` is the verdict's own
    measure (the runner gives it: this layer does not import the results'); while it says no, it is
    asked again every second of simulated time. Without it a run that settled at once could stop
    within its start's input transient and be called oscillating where its full run is not (the
    golden sweep's offset-0 cases of the state-dependent weight, issue 36). For a time-invariant
    loop (the true state or no noise, a flat floor) the run after that stays in the band, so the
    full run's verdict is the same; for a noisy loop that is an empirical rule (docs/model.md,
    "Runs that stop once decided"). A run that leaves the sane states stops at once as before
    (:func:`check_state`)."""

    def __init__(self, sc, smooth=None):
        self.band = sc.metrics.settle_band_m
        self.dt = sc.dt_s
        self.hold_steps = max(1, math.ceil(sc.metrics.hold_s / sc.dt_s - 1e-9))
        self.every = max(1, math.ceil(1.0 / sc.dt_s - 1e-9))  # smooth asked again after this many steps
        self.smooth = smooth
        self.out = -1  # the last row outside the band (-1: none yet)
        self.next_ask = 0  # the first row at which smooth is asked (again)

    def converged(self, k: int, kappa: float, tr=None) -> bool:
        if not abs(kappa) <= self.band:
            self.out = k
            return False
        if k - (self.out + 1) < self.hold_steps:
            return False
        if self.smooth is None or tr is None:
            return True
        if k < self.next_ask:
            return False
        if self.smooth(tr, k):
            return True
        self.next_ask = k + self.every
        return False

    def detail(self, k: int) -> str:
        return (
            f"stopped once decided (simulation.stop_when_decided): within {self.band:g} m for "
            f"{(k - (self.out + 1)) * self.dt:g} s after settling at {(self.out + 1) * self.dt:.1f} s"
        )


def simulate(
    sys: System,
    progress=None,
    progress_every: int = 100,
    phases: np.ndarray | None = None,
    faults: _faults.Faults | None = None,
    compiled: bool = True,
    smooth=None,
) -> Trajectory:
    """Run the closed loop for the scenario's duration (or until it must stop).

    ``phases`` (n_steps, 6), if given, receives the wall time of each phase of each
    control step (see ``PHASES``; the PIQP solve alone is in the trajectory). The step is
    :class:`auvsim.loop.control_step.FusedStep` where the controller and the estimator declare
    their compiled forms (:func:`compiled_form`): then its call before the QP is in ``qp_build``
    (``estimator`` and ``linearise`` are NaN), the QP solver call in ``qp_solve_and_update``,
    its call after the QP in ``recording``. ``faults`` (default: those of
    :func:`auvsim.loop.faults.injected`): a measurement or plant hook makes the work between
    steps Python (``Plant.step``, ``Sensors.measure``), a covariance hook the estimator's step
    (its ``step_flags``). ``compiled=False``: every part through its Python methods (the
    reference the compiled step is tested against; the same numbers bit for bit). ``smooth(tr, k)``:
    with ``simulation.stop_when_decided``, whether the input of the run up to row ``k`` is smooth as
    the verdict judges it (:class:`Decided`)."""
    from .control_step import OUTCOME, FusedStep, control_records, record_info  # loads the controllers' solvers

    faults = faults or _faults.active() or _faults.Faults()
    sc = sys.scenario
    n = sc.n_steps
    dt = sc.dt_s
    ref = sc.reference.altitude_m
    dyn = sys.dyn_plant
    tr = Trajectory.allocate(n, list(sys.sensors.names), dyn.names, dyn.units)
    pred = tr.predictions = None
    if sc.output.predictions and hasattr(sys.controller, "prediction") and hasattr(sys.controller, "N"):
        N = int(sys.controller.N)
        pred = tr.predictions = {"beta_rad": np.full((n, N), math.nan), "state": np.full((n, N, dyn.nx), math.nan)}
    z = initial_plant_state(sys)
    NX = dyn.nx
    plant, sensors, ctrl, ekf = sys.plant, sys.sensors, sys.controller, sys.ekf
    tr.noise_states = tuple(dyn.names[i] for i in getattr(ekf, "consistency_states", ()))
    noise_scale = 1.0 / math.sqrt(dt) if sys.floor.driven_by_noise else 0.0
    rng_floor = sys.rng_floor
    truth = ekf is None
    srec, crec = state_records(tr), control_records(tr)
    measure_hook, plant_hook = faults.measurement, faults.plant
    form = compiled_form(ctrl) if compiled else None
    ekf_form = None if truth or faults.covariance is not None else compiled_form(ekf)
    fused = (
        FusedStep(form, ekf_form, ekf, z[:NX] if truth else ekf.x, crec, tr.est_flags, phases is not None)
        if form is not None and (truth or ekf_form is not None)
        else None
    )
    separate = (record_info, crec, np.zeros(len(OUTCOME)), np.zeros((0, 0)))
    warm_up(sys, z, fused, srec, crec)
    python_between = not compiled or measure_hook is not None or plant_hook is not None
    between = None if python_between else Between(sys, n + 1, noise_scale, srec)
    nees_compiled = between is not None and between.nees_here  # the NEES in advance's call
    if between is not None:
        y = between.first_measurement(z)
    else:
        y = sensors.measure(z[:NX])
        if measure_hook is not None:
            measure_hook(0, y)
    if not truth and hasattr(ekf, "start"):  # the initial estimate from the first reading
        try:
            ekf.start(z[:NX].copy(), y, sys.rng_initial)
        except _guest.PluginError as exc:
            raise exc.at("the start (t = 0 s)") from None
    beta = 0.0
    tr.end_reason = "completed"
    tr.end_time_s = n * dt
    ok = record_and_check(0, dt, z, y, srec, ref, LIMITS)  # row k is recorded and checked with the work of step k - 1
    decide = Decided(sc, smooth) if sc.simulation.stop_when_decided else None
    k = 0
    try:
        for k in range(n):
            tr.n = k + 1
            stop = None if ok else check_state(z, ref)
            if stop is not None:
                tr.end_reason, tr.end_detail = stop
                tr.end_time_s = k * dt
                break
            if decide is not None and decide.converged(k, z[IK], tr):
                tr.end_detail = decide.detail(k)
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
                beta, t1 = _separate_step(k, beta, y, z, tr, ctrl, ekf, separate, t0, phases, faults)
            tr.step_time_s[k] = t1 - t0
            if phases is not None:
                phases[k, 5] = t1 - t0
            if pred is not None and tr.status[k] == SOLVED:  # output.predictions: the step's plan, outside its time
                pred["beta_rad"][k], pred["state"][k] = ctrl.prediction()
            if faults.control is not None:
                faults.control(k, ctrl)
            # the NEES (of the state before the plant's step), the plant with its floor noise, the next measurement
            # then the next step's records and stop check
            e = math.nan if truth or nees_compiled else ekf.nees(z[:NX])
            eb = math.nan if truth or nees_compiled or not hasattr(ekf, "nees_block") else ekf.nees_block(z[:NX])
            if between is not None:  # compiled
                ok = between.advance(k, z, beta)
                if nees_compiled:
                    e, eb = between.out[0], between.out[1]
            else:
                xi = rng_floor.standard_normal() * noise_scale if noise_scale else 0.0
                plant.step(z, beta, xi)
                if plant_hook is not None:
                    plant_hook(k, z)
                y = sensors.measure(z[:NX])
                if measure_hook is not None:
                    measure_hook(k + 1, y)
                ok = k + 1 >= n or record_and_check(k + 1, dt, z, y, srec, ref, LIMITS)
            if not truth:  # consistency against the true state: diagnostics, outside the timed step
                tr.nees[k] = e
                tr.nees_noise_states[k] = eb
                tr.nis[k] = ekf.nis[0] if k > 0 else math.nan
            if _interrupt.requested():
                raise KeyboardInterrupt
            if progress is not None and (k + 1) % progress_every == 0:
                progress(k + 1, n)
    except _guest.PluginError as exc:  # a plug-in's call failed: the step and the time it failed at
        raise exc.at(f"step {k} (t = {k * dt:g} s)") from None
    if progress is not None:
        progress(n, n)
    return tr.trimmed()
