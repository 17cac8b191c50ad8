"""The EKF of a scenario: noise covariances from the scenario, the sea floor's defaults for x_f."""

from __future__ import annotations

import numpy as np

from .ekf import EKF


def make_ekf(sc, dyn, sensors, x_trim: np.ndarray, floor) -> EKF:
    """The EKF on the internal model ``dyn`` (eqs. 20-21) with process noise ``estimator.process_std``
    and initial uncertainty ``estimator.initial_std``; where those leave ``x_f`` (or ``kappa``) open,
    the sea floor's defaults (or the altitude sensor's std). The gate threshold is the chi-square
    quantile of ``estimator.gate_probability`` for the number of sensors."""
    h = sc.dt_s
    ps, is_ = sc.estimator.process_std, sc.estimator.initial_std
    xf_proc = ps.x_f if ps.x_f is not None else floor.process_std_xf(h)
    Qn = np.diag(np.array([ps.u, ps.w, ps.q, ps.theta, ps.kappa, xf_proc]) ** 2)
    k0 = is_.kappa if is_.kappa is not None else sc.sensors.altitude.std_m
    xf0 = is_.x_f if is_.x_f is not None else floor.initial_std_xf()
    cov0 = np.diag(np.maximum(np.array([is_.u, is_.w, is_.q, is_.theta, k0, xf0]), 1e-9) ** 2)
    ekf = EKF.for_vehicle(dyn, h, H=sensors.H, R=sensors.R, Qn=Qn, x0=x_trim, cov0=cov0)
    if sc.estimator.gate_probability is not None:
        from scipy.stats import chi2

        ekf.gate = float(chi2.ppf(sc.estimator.gate_probability, len(sensors.names)))
    return ekf
