"""Every dataset a run records, declared once: its name in the trajectory, its path in the results
file, its columns, its units and its meaning.

:class:`~auvsim.loop.simulate.Trajectory` allocates its arrays from :data:`RECORDS` (the float
ones as views of one :class:`~auvsim.core.jit.Arena`, so the compiled writers of
:mod:`auvsim.loop.control_step` and :mod:`auvsim.loop.between_steps` reach them by name through a
slot table); :func:`auvsim.results.runfile.write_run_group` writes one dataset per record, with
its units, long name, column labels and dimension scales; the readers (:mod:`auvsim.results.readers`)
take the column dimensions and long names from here. Adding a dataset is one :class:`Record` line
(``tests/test_records.py`` adds one and finds it in the trajectory and in the file).

Columns: ``None`` one value per step; a dimension of :data:`DIMS` (``"state_var"`` the
vehicle's states, ``"position"``, ``"slack_bound"``) or ``"sensor"`` (one column per sensor of the run).
Units: CF text; ``STATE`` the state's units column by column, ``STATE_SQUARED`` their
squares, ``SENSORS`` the units of the run's sensors.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from ..estimation.flags import ESTIMATOR_FLAGS
from ..mpc.base import STATUS_NAMES
from ..vehicle.state import IK, STATE_NAMES, STATE_UNITS
from ..world.sensors import SENSOR_UNITS

# the column dimensions of a run group (netCDF-4 dimension scales) with their labels; "sensor"'s
# labels are the run's sensors, "state_var"'s the run's vehicle's states (the paper's six lead,
# auvsim.vehicle.composed; these labels are the default vehicle's)
DIMS = {"state_var": STATE_NAMES, "position": ("x", "z"), "slack_bound": ("pitch", "altitude")}
PAPER_STATE_NAMES, PAPER_STATE_UNITS = STATE_NAMES, STATE_UNITS
STATE, STATE_SQUARED, SENSORS = "<state>", "<state^2>", "<sensors>"
# CF 1.8 (section 4.4): a time coordinate's units are "<unit> since <epoch>"; t = 0 is the run's start
TIME_UNITS = "seconds since 1970-01-01 00:00:00"


@dataclass(frozen=True)
class Record:
    """One recorded dataset (see the module docstring for ``columns`` and ``units``)."""

    name: str  # the trajectory's attribute
    path: str  # the dataset in a run group
    units: str
    long_name: str
    columns: str | None = None
    dtype: type = np.float64  # float records share the trajectory's arena; integer ones are arrays of their own
    attrs: dict = field(default_factory=dict)  # further attributes of the dataset (notes, codes)

    def width(self, n_sensors: int, n_states: int = len(STATE_NAMES)) -> int | None:
        """Columns per step (None: one value); ``n_states`` the vehicle's state vector's length."""
        if self.columns is None:
            return None
        if self.columns == "state_var":
            return n_states
        return n_sensors if self.columns == "sensor" else len(DIMS[self.columns])

    def unit_text(self, sensor_names, state_units=STATE_UNITS) -> str:
        """The dataset's ``units`` attribute (one unit per column, comma separated)."""
        if self.units == STATE:
            return ",".join(state_units)
        if self.units == STATE_SQUARED:
            return ",".join(f"({u})^2" for u in state_units)
        if self.units == SENSORS:
            return ",".join(SENSOR_UNITS[n] for n in sensor_names)
        return self.units

    def labels(self, sensor_names, state_names=STATE_NAMES) -> tuple[str, ...]:
        """The column labels (the dataset's ``columns`` attribute); () for one value per step."""
        if self.columns is None:
            return ()
        if self.columns == "state_var":
            return tuple(state_names)
        return tuple(sensor_names) if self.columns == "sensor" else DIMS[self.columns]


@dataclass(frozen=True)
class Derived:
    """A dataset of the results file computed from the records when it is written
    (``compute(trajectory, reference_altitude_m)``), placed after the record ``after``."""

    path: str
    units: str
    long_name: str
    after: str
    compute: object
    attrs: dict = field(default_factory=dict)


def _altitude(tr, ref_alt: float) -> np.ndarray:
    return tr.state[:, IK] + ref_alt


def _floor_height(tr, ref_alt: float) -> np.ndarray:
    return tr.position_m[:, 1] - _altitude(tr, ref_alt)


R = Record
RECORDS = (
    R(
        "time_s",
        "time_s",
        TIME_UNITS,
        "time of the control step",
        attrs={
            "standard_name": "time",
            "calendar": "standard",
            "comment": "simulated time in seconds from the start of the run; the epoch of the units is nominal",
        },
    ),
    R("state", "plant/state", STATE, "true state", "state_var"),
    R(
        "position_m",
        "plant/position_m",
        "m",
        "earth-frame position",
        "position",
        attrs={"note": "earth frame, x along track, z up"},
    ),
    R("floor_angle_rad", "plant/floor_angle_rad", "rad", "sea-floor angle under the vehicle"),
    R(
        "measurement",
        "measurement/y",
        SENSORS,
        "sensor readings",
        "sensor",
        attrs={"note": "altitude reported as altitude minus reference"},
    ),
    R("estimate", "estimate/state", STATE, "state estimate", "state_var"),
    R("covariance_diag", "estimate/covariance_diag", STATE_SQUARED, "diagonal of the estimate covariance", "state_var"),
    R(
        "est_flags",
        "estimate/flags",
        "1",
        "estimator flags",
        dtype=np.int8,
        attrs={"codes": json.dumps({str(k): v for k, v in ESTIMATOR_FLAGS.items()}), "note": "bit field per step"},
    ),
    R("nees", "estimate/nees", "1", "normalised estimation error squared against the true state"),
    R("nis", "estimate/nis", "1", "normalised innovation squared of the step's update"),
    R(
        "nees_noise_states",
        "estimate/nees_noise_states",
        "1",
        "NEES of the states that carry noise, with their full covariance block (the group attribute noise_states)",
    ),
    R("beta_rad", "control/beta_rad", "rad", "rudder angle applied over the step"),
    R("input_weight", "control/input_weight", "m^2/rad^2", "input weight P_c of the step"),
    R("status", "solver/status", "1", "PIQP status code", dtype=np.int16, attrs={"codes": json.dumps(STATUS_NAMES)}),
    R("iterations", "solver/iterations", "1", "PIQP iterations", dtype=np.int32),
    R("solve_time_s", "solver/solve_time_s", "s", "wall time of the QP solve"),
    R("slack", "solver/slack", "rad,m", "slack of the softened pitch and altitude bounds", "slack_bound"),
    R("step_time_s", "step_time_s", "s", "wall time of the whole control step"),
)
del R
DERIVED = (
    Derived("plant/altitude_m", "m", "altitude above the sea floor", "state", _altitude),
    Derived(
        "seafloor/height_m",
        "m",
        "sea-floor height under the vehicle",
        "floor_angle_rad",
        _floor_height,
        attrs={"note": "earth frame, up, under the vehicle"},
    ),
)


def allocate(rows: int, sensor_names, n_states: int = len(STATE_NAMES)) -> tuple[dict, object]:
    """The arrays of every record for ``rows`` steps: ``(arrays by name, arena)``. Floats are
    NaN until written (``time_s`` 0), integers 0; the float ones are views of the arena."""
    from ..core.jit import Arena

    n_s = len(sensor_names)
    floats = {
        r.name: (rows,) if r.width(n_s, n_states) is None else (rows, r.width(n_s, n_states))
        for r in RECORDS
        if r.dtype == np.float64
    }
    arena = Arena(floats)
    arena.buf[:] = math.nan
    arena["time_s"][:] = 0.0
    arrays = {}
    for r in RECORDS:
        if r.dtype == np.float64:
            arrays[r.name] = arena[r.name]
        else:
            w = r.width(n_s, n_states)
            arrays[r.name] = np.zeros((rows,) if w is None else (rows, w), dtype=r.dtype)
    return arrays, arena


def column_dims() -> dict:
    """The column dimension of every 2-D dataset of a run group (path -> dimension)."""
    return {r.path: r.columns for r in RECORDS if r.columns is not None}


def long_names() -> dict:
    """The long name of every dataset of a run group (path -> text)."""
    return {**{r.path: r.long_name for r in RECORDS}, **{d.path: d.long_name for d in DERIVED}}
