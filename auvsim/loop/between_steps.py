"""What the closed loop does between two control steps, in compiled calls: the row of the true
state, the stop check, the plant's RK4 period and the next measurement.

Measured on fig. 5 (1,250 steps, 2 vCPUs): the case cost 1.47 x the sum of its control
steps; of the ~82 us per step outside the step, the sensors' draw and product took 7 us,
the stop check 7 us (``np.all(np.isfinite(z))`` and the Python comparisons), the top-of-step
records about 5 us and the plant 14 us. Here the noise of every measurement and of the
floor is drawn once per run, in one call per stream (a numpy ``Generator`` gives the same
numbers drawn at once as drawn one at a time, so the results are bit-identical), and the
rest is one kernel call per step (:func:`advance`: the NEES, the plant, the next measurement,
and the next step's records and stop check), through :func:`advance_at`, which takes the run's
arrays by address in one table (:class:`auvsim.core.addressed.ArrayTable`) instead of four tuples of
arrays: the call 7.2-8.1 -> 2.9 us, the whole loop about 4 us a step less (fig. 7-like LTV run,
1,250 steps: 51-53 against 54-57 us a step, same results bit for bit).

The sensors' matrix ``H`` has one 1 per row (each sensor reads one state), so the row sum
``sum_j H[i, j] x[j]`` is exact in any order: it equals ``np.dot`` bit for bit (NaN and
infinities propagate the same way).
"""

from __future__ import annotations

import math

import numpy as np

from ..core import addressed as _at
from ..core.addressed import ArrayTable
from ..core.jit import kernel, slot_index, view1, view2
from ..estimation.algebra import nees, nees_block
from ..vehicle.state import IK, IQ, ITH, IU, IW
from ..world.plant import plant_step

# the stop rule's limits (auvsim.loop.simulate.check_state and the compiled state_ok below): a state beyond
# them has diverged; a surge speed below the stall speed has stalled
SANE = {"u_max_mps": 20.0, "w_max_mps": 20.0, "q_max_radps": 20.0, "kappa_max_m": 1e5}
STALL_SPEED_MPS = 0.05  # eq. (4) is undefined at V = 0
LIMITS = (SANE["u_max_mps"], SANE["w_max_mps"], SANE["q_max_radps"], SANE["kappa_max_m"], STALL_SPEED_MPS)  # state_ok's

# the trajectory's records of the true state at the top of a step (auvsim.loop.records)
STATE_RECORDS = ("time_s", "state", "position_m", "floor_angle_rad", "measurement")
SR = slot_index("StateRecord", STATE_RECORDS)


@kernel(inline=True)
def record_state(k, dt, z, y, rec):
    """Row ``k`` of the trajectory's true-state records (time, state, position, floor angle,
    measurement) into ``rec = (tb, ts)``: its float arena with the slots of :data:`STATE_RECORDS`."""
    tb, ts = rec
    view1(tb, ts, SR.time_s)[k] = k * dt
    state, position, measurement = view2(tb, ts, SR.state), view2(tb, ts, SR.position_m), view2(tb, ts, SR.measurement)
    n = state.shape[1]  # the vehicle's state, then X, Z, theta* (auvsim.world.plant)
    for i in range(n):
        state[k, i] = z[i]
    position[k, 0] = z[n]
    position[k, 1] = z[n + 1]
    view1(tb, ts, SR.floor_angle_rad)[k] = z[n + 2]
    for i in range(y.shape[0]):
        measurement[k, i] = y[i]


@kernel(inline=True)
def state_ok(z, ref_alt, u_max, w_max, q_max, kappa_max, stall_speed):
    """True when the run may go on at state ``z``: exactly the states for which
    :func:`auvsim.loop.simulate.check_state` returns ``None``."""
    for i in range(z.shape[0]):
        if not math.isfinite(z[i]):
            return False
    u, w, q, th, kap = z[IU], z[IW], z[IQ], z[ITH], z[IK]
    if abs(th) > math.pi:
        return False
    if abs(u) > u_max or abs(w) > w_max or abs(q) > q_max or abs(kap) > kappa_max:
        return False
    if kap + ref_alt <= 0.0:
        return False
    return not (u < stall_speed)


@kernel
def record_and_check(k, dt, z, y, rec, ref_alt, limits):
    """:func:`record_state` then :func:`state_ok` (``limits``: u, w, q, kappa maxima and the stall
    speed)."""
    record_state(k, dt, z, y, rec)
    return state_ok(z, ref_alt, limits[0], limits[1], limits[2], limits[3], limits[4])


@kernel(inline=True)
def measure_into(H, z, noise, y):
    """``y = H z[:n] + noise`` (one sensor per row of ``H``, ``n`` its columns)."""
    for i in range(H.shape[0]):
        s = 0.0
        for j in range(H.shape[1]):
            s += H[i, j] * z[j]
        y[i] = s + noise[i]


@kernel
def advance(k, beta, z, plant, sensing, filt, rec, rows, ref_alt, limits, out):
    """The NEES of the estimate against the true state (as ``EKF.nees``, into ``out[0]``, and
    ``EKF.nees_block``, the states that carry noise, into ``out[1]``; NaN when the estimate is empty:
    no filter) with ``filt = (x_hat, cov, L, zs, err, idx, eb, cb, Lb, zb)``, then control
    period ``k`` of the plant (:func:`auvsim.world.plant.plant_step` with ``plant = (vm, dt,
    substeps, profiled, fp, work)``, floor noise ``xis[k]``) and measurement ``k + 1`` (noise
    row ``k + 1``) into ``y``, with ``sensing = (H, noise, xis, y)``; then, if the trajectory has
    row ``k + 1`` (of ``rows``), that row of the true-state records and :func:`state_ok` (the
    next step's top, in the same call). Returns whether the run may go on."""
    x_hat, cov, L, zs, err, idx, eb, cb, Lb, zb = filt
    vm, dt, substeps, profiled, fp, work = plant
    H, noise, xis, y = sensing
    out[0] = math.nan
    out[1] = math.nan
    if x_hat.shape[0] > 0:
        for i in range(x_hat.shape[0]):
            err[i] = x_hat[i] - z[i]
        out[0] = nees(err, cov, L, zs)
        out[1] = nees_block(err, cov, idx, eb, cb, Lb, zb)
    plant_step(vm, z, beta, xis[k], dt, substeps, profiled, fp, work)
    measure_into(H, z, noise[k + 1], y)
    return k + 1 >= rows or record_and_check(k + 1, dt, z, y, rec, ref_alt, limits)


# the rows of a Between's ArrayTable (auvsim.core.addressed), fixed for a run: the vehicle model, the
# floor profile, the plant's scratch, the sensors' matrix, the drawn measurement and floor noise, the
# measurement, the filter's arrays for the NEES (:meth:`auvsim.estimation.ekf.EKF.nees_arrays`), the
# trajectory's float arena and slot table, the NEES out, and the numbers (dt, the reference altitude,
# the stop rule's LIMITS)
BETWEEN_ROWS = {
    **{"P": "f64", "fns": "i64", "fp": "f64", "work": "f64", "H": "f64", "noise": "f64", "xis": "f64", "y": "f64"},
    **{"x_hat": "f64", "cov": "f64", "L": "f64", "zs": "f64", "err": "f64", "idx": "i64", "eb": "f64"},
    **{"cb": "f64", "Lb": "f64", "zb": "f64", "tb": "f64", "ts": "i64", "out": "f64", "numbers": "f64"},
}
BR = slot_index("BetweenRow", BETWEEN_ROWS)


@kernel
def advance_at(T, k, beta, z, substeps, profiled, rows):
    """:func:`advance` on the arrays of the table ``T`` (:data:`BETWEEN_ROWS`; ``numbers``: dt, the
    reference altitude and :data:`LIMITS`): two array arguments and the step's numbers instead of
    four tuples of arrays (numba unboxes a tuple of arrays per call: about 3 us of the call)."""
    f, f2, i1 = _at.f64, _at.f64_2, _at.i64
    num = f(T, BR.numbers)
    filt = (f(T, BR.x_hat), f2(T, BR.cov), f2(T, BR.L), f(T, BR.zs), f(T, BR.err), i1(T, BR.idx), f(T, BR.eb))
    filt = filt + (f2(T, BR.cb), f2(T, BR.Lb), f(T, BR.zb))
    plant = ((f(T, BR.P), i1(T, BR.fns)), num[0], substeps, profiled, f(T, BR.fp), f2(T, BR.work))
    sensing = (f2(T, BR.H), f2(T, BR.noise), f(T, BR.xis), f(T, BR.y))
    rec = (f(T, BR.tb), _at.i64_2(T, BR.ts))
    limits = (num[2], num[3], num[4], num[5], num[6])
    return advance(k, beta, z, plant, sensing, filt, rec, rows, num[1], limits, f(T, BR.out))


def state_records(tr) -> tuple:
    """The trajectory ``tr`` as :func:`record_state` takes it."""
    return tr.arena.buf, tr.arena.slots(STATE_RECORDS)


class Between:
    """The loop's work between control steps for one run, with every random number of the run
    drawn up front (``rows`` measurements, ``rows - 1`` floor-noise values)."""

    def __init__(self, sys, rows: int, noise_scale: float, rec: tuple):
        sensors = sys.sensors
        self.H = np.ascontiguousarray(sensors.H)
        self.noise = sensors.rng.standard_normal((rows, len(sensors.names)))
        self.noise *= sensors.std
        xis = (
            sys.rng_floor.standard_normal(max(rows - 1, 0)) * noise_scale if noise_scale else np.zeros(max(rows - 1, 0))
        )
        self.y = np.zeros(len(sensors.names))
        # the NEES of the filter's estimate is computed in the same call (``EKF.nees``'s arithmetic)
        # (an estimator without ``nees_arrays`` has its NEES computed by the loop, :attr:`nees_here` False)
        self.nees_here = sys.ekf is not None and hasattr(sys.ekf, "nees_arrays")
        filt = (
            sys.ekf.nees_arrays()
            if self.nees_here
            else (
                np.zeros(0),
                np.zeros((0, 0)),
                np.zeros((0, 0)),
                np.zeros(0),
                np.zeros(0),
                np.zeros(0, dtype=np.int64),
                np.zeros(0),
                np.zeros((0, 0)),
                np.zeros((0, 0)),
                np.zeros(0),
            )
        )
        self.out = np.zeros(2)  # the NEES of the last call: all states, the states that carry noise
        # :func:`advance_at`'s table and numbers (``rec``: the trajectory's true-state records, rows - 1 steps)
        (P, fns), dt, substeps, profiled, fp, work = sys.plant.kernel_args()
        numbers = np.array([dt, float(sys.scenario.reference.altitude_m), *LIMITS])
        arrays = dict(P=P, fns=fns, fp=fp, work=work, H=self.H, noise=self.noise, xis=xis, y=self.y)
        arrays.update(zip(("x_hat", "cov", "L", "zs", "err", "idx", "eb", "cb", "Lb", "zb"), filt))
        arrays.update(tb=rec[0], ts=rec[1], out=self.out, numbers=numbers)
        self._table = ArrayTable.of(arrays, BETWEEN_ROWS)
        self._T = self._table.table
        self._scalars = (int(substeps), bool(profiled), rows - 1)

    def first_measurement(self, z: np.ndarray) -> np.ndarray:
        """The measurement of the initial state (row 0 of the drawn noise)."""
        measure_into(self.H, z, self.noise[0], self.y)
        return self.y

    def advance(self, k: int, z: np.ndarray, beta: float) -> bool:
        """The NEES of the filter's estimate at step ``k`` (into :attr:`out`; NaN without a
        filter), the plant over period ``k`` with its floor noise, measurement ``k + 1`` (into
        :attr:`y`), and the records and stop check of step ``k + 1``. Returns whether the run may
        go on."""
        return advance_at(self._T, k, float(beta), z, *self._scalars)
