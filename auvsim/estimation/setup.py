"""The EKF of a scenario: noise covariances from the scenario, the sea floor's defaults for x_f."""

from __future__ import annotations

import numpy as np

from .ekf import EKF

# Process-noise std per control step where ``estimator.process_std`` leaves a state open.
# The paper's Euler filter keeps 0.1's values (its model error is large in manoeuvres: no
# value is consistent both there and in cruise); the RK4 filter's model is the plant's, so
# only the floor noise entering through x_f remains: see docs/reproduction.md.
# A vehicle model's further states (an actuator, ``extra``) get the std of the body velocities.
EULER_PROCESS_STD = {"u": 1e-3, "w": 1e-3, "q": 1e-3, "theta": 1e-4, "kappa": 1e-3, "extra": 1e-3}
RK4_PROCESS_STD = {"u": 1e-5, "w": 1e-5, "q": 1e-5, "theta": 1e-5, "kappa": 1e-4, "extra": 1e-5}


FLOOR_ANGLE_STD0 = 0.01  # initial std of the floor angle theta* where a vehicle model carries it [rad]


def noise_states(dyn, x_trim: np.ndarray) -> tuple[int, ...]:
    """The states whose estimation error carries noise: the sea-floor filter x_f, driven by the
    floor's white noise, and every state it reaches through the internal model's dynamics (a
    structural non-zero of ``df/dx`` at the trim or near it), with kappa, which the altimeter's
    noise enters. The rest (for the default vehicle u, w, q: the filter knows the rudder, and no
    noise drives them) have errors that only decay, and whose normalised squares tend to 0: summed
    into the NEES they pull it below its band (docs/model.md)."""
    from ..vehicle.state import IK, IXF

    n = x_trim.shape[0]
    A0 = np.abs(dyn.jacobians(x_trim, 0.0)[0])
    x1 = x_trim + 1e-3 * np.linspace(1.0, 2.0, n)
    reach = (A0 + np.abs(dyn.jacobians(x1, 0.01)[0])) > 0.0  # reach[i, j]: state j drives state i
    got = {IXF, IK}
    todo = [IXF, IK]
    while todo:
        j = todo.pop()
        for i in np.flatnonzero(reach[:, j]):
            if int(i) not in got:
                got.add(int(i))
                todo.append(int(i))
    return tuple(sorted(got))


def make_ekf(sc, dyn, sensors, x_trim: np.ndarray, floor) -> EKF:
    """The EKF on the internal model ``dyn`` (eqs. 20-21) with process noise ``estimator.process_std``
    and initial uncertainty ``estimator.initial_std``; where those leave ``x_f`` (or ``kappa``) open,
    the sea floor's defaults (or the altitude sensor's std). The gate threshold is the chi-square
    quantile of ``estimator.gate_probability`` for the number of sensors."""
    h = sc.dt_s
    est = sc.estimator
    ps, is_ = est.process_std, est.initial_std
    rk4 = est.discretisation == "rk4"
    defaults = RK4_PROCESS_STD if rk4 else EULER_PROCESS_STD
    # a state the vehicle model holds constant (the DSRV's surge) is known: no noise, no initial error
    const = set(getattr(dyn, "constants", {}))
    std = [
        0.0 if k in const and getattr(ps, k) is None else defaults[k] if getattr(ps, k) is None else getattr(ps, k)
        for k in ("u", "w", "q", "theta", "kappa")
    ]
    xf_proc = ps.x_f if ps.x_f is not None else floor.process_std_xf(h)
    extras = tuple(dyn.names[6:])  # a model's further states (actuators): modelled exactly, known at the start
    Qn = np.diag(
        np.array([*std, xf_proc, *(defaults["theta" if n == "theta_floor" else "extra"] for n in extras)]) ** 2
    )
    k0 = is_.kappa if is_.kappa is not None else sc.sensors.altitude.std_m
    xf0 = is_.x_f if is_.x_f is not None else floor.initial_std_xf()
    init = [0.0 if k in const else getattr(is_, k) for k in ("u", "w", "q", "theta")]
    # the floor angle theta* (a composed model's state): the floor's initial slope is not known to the filter
    cov0 = np.diag(
        np.maximum(np.array([*init, k0, xf0, *(FLOOR_ANGLE_STD0 if n == "theta_floor" else 0.0 for n in extras)]), 1e-9)
        ** 2
    )
    ekf = EKF.for_vehicle(
        dyn,
        h,
        H=sensors.H,
        R=sensors.R,
        Qn=Qn,
        x0=x_trim,
        cov0=cov0,
        rk4_substeps=sc.simulation.substeps if rk4 else None,
    )
    if sc.estimator.gate_probability is not None:
        from ..core.chi2 import chi2_ppf

        ekf.gate = float(chi2_ppf(sc.estimator.gate_probability, len(sensors.names)))
        # the spec refuses probabilities whose threshold underflows: a gate of 0 would mean "no gate"
        assert ekf.gate > 0.0, (sc.estimator.gate_probability, ekf.gate)
    ekf.set_consistency_states(noise_states(dyn, x_trim))
    ekf.sampled_start = est.initial_estimate == "sampled"
    ekf.start_index = sensors.names.index("altitude")
    return ekf
