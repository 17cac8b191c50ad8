"""Summary figures and the verdict of one run, computed from its records.

Works on plain arrays, so that it serves a run in memory and a run read back
from HDF5 alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .estimation.flags import FLAG_REJECTED, FLAG_REPAIRED
from .mpc.base import Status
from .mpc.cost import closed_loop_cost
from .vehicle.state import IK, ITH

# key -> (label, unit, format)
FIELDS: dict[str, tuple[str, str, str]] = {
    "verdict": ("verdict", "", "s"),
    "verdict_rule": ("rule", "", "s"),
    "end_detail": ("ended because", "", "s"),
    "end_time_s": ("ended at", "s", ".1f"),
    "headed_backward": ("headed backward (|theta| > pi/2)", "", "s"),
    "backward_first_time_s": ("  first time backward", "s", ".1f"),
    "backward_duration_s": ("  time spent backward", "s", ".1f"),
    "settling_time_s": ("settling time", "s", ".1f"),
    "final_error_m": ("final tracking error", "m", ".3f"),
    "rms_error_m": ("RMS tracking error", "m", ".3f"),
    "iae_m_s": ("IAE", "m s", ".1f"),
    "closed_loop_cost": ("closed-loop cost J (eq. 28 summed, true state)", "", ".4g"),
    "max_abs_beta_rad": ("max |beta|", "rad", ".3f"),
    "tv_beta_rad": ("total variation of beta", "rad", ".2f"),
    "time_at_bound_s": ("time at the beta bound", "s", ".1f"),
    "min_altitude_m": ("min altitude", "m", ".2f"),
    "max_abs_theta_rad": ("max |theta|", "rad", ".3f"),
    "state_bound_violation_max": ("max state-bound violation (- = no bounds)", "rad or m", ".3g"),
    "state_bound_violation_time_s": ("time violating state bounds", "s", ".1f"),
    "qp_failures": ("QP failures", "steps", "d"),
    "measurements_rejected": ("measurements rejected (gate or not finite)", "steps", "d"),
    "covariance_repairs": ("EKF covariance repairs", "steps", "d"),
    "solve_time_median_ms": ("PIQP solve median", "ms", ".3f"),
    "solve_time_p95_ms": ("PIQP solve p95", "ms", ".3f"),
    "solve_time_max_ms": ("PIQP solve max", "ms", ".3f"),
    "step_time_median_ms": ("control step median", "ms", ".3f"),
    "step_time_p95_ms": ("control step p95", "ms", ".3f"),
    "step_time_max_ms": ("control step max", "ms", ".3f"),
}


@dataclass(frozen=True)
class MetricSpec:
    """What the summary needs of a scenario (SI units)."""
    dt_s: float
    duration_s: float
    reference_altitude_m: float
    beta_max_rad: float
    settle_band_m: float
    hold_s: float
    pitch_max_rad: float | None = None
    altitude_min_m: float | None = None
    Rc: float = 10.0

    @classmethod
    def from_scenario(cls, sc) -> MetricSpec:
        """The metric settings of a validated scenario."""
        sb = sc.controller.state_bounds
        return cls(sc.dt_s, sc.n_steps * sc.dt_s, sc.reference.altitude_m, sc.controller.beta_max_rad,
                   sc.metrics.settle_band_m, sc.metrics.hold_s, sb.pitch_max_rad, sb.altitude_min_m,
                   sc.controller.weights.Rc)


def _pct(x: np.ndarray, q: float) -> float:
    x = x[np.isfinite(x)]
    return float(np.percentile(x, q)) if x.size else math.nan


def settling_time(t: np.ndarray, err: np.ndarray, band: float) -> float:
    """First time after which ``|err| <= band`` holds to the last sample; NaN if the last is outside."""
    out = ~(np.abs(err) <= band)
    if out.size == 0 or out[-1]:
        return math.nan
    idx = np.flatnonzero(out)
    return float(t[0]) if idx.size == 0 else float(t[idx[-1] + 1])


def summarise(time_s, state, beta, status, solve_time_s, step_time_s, end_reason: str, end_time_s: float,
              end_detail: str, spec: MetricSpec, est_flags=None, input_weight=None) -> dict:
    """Every figure of the summary table (SI units, times in the ``_ms`` keys in milliseconds)."""
    dt = spec.dt_s
    kap = state[:, IK]
    th = state[:, ITH]
    finite = np.isfinite(kap)
    alt = kap + spec.reference_altitude_m
    b = beta[np.isfinite(beta)]
    ran = status != Status.NOT_RUN
    s: dict = {}

    ts = settling_time(time_s[finite], kap[finite], spec.settle_band_m)
    if end_reason != "completed":
        verdict = end_reason
        rule = {"diverged": "state non-finite, outside the sane range, or |theta| > pi",
                "collision": "altitude reached 0 m", "stalled": "surge speed fell below 0.05 m/s"}[end_reason]
    else:
        ok = math.isfinite(ts) and ts <= spec.duration_s - spec.hold_s
        verdict = "converged" if ok else "not converged"
        rule = (f"|tracking error| <= {spec.settle_band_m:g} m from the settling time to the end, "
                f"settled at least {spec.hold_s:g} s before the end")
    s["verdict"] = verdict
    s["verdict_rule"] = rule
    s["end_detail"] = end_detail or "ran for the whole duration"
    s["end_time_s"] = float(end_time_s)

    back = np.abs(th) > math.pi / 2
    s["headed_backward"] = "yes" if back.any() else "no"
    s["backward_first_time_s"] = float(time_s[np.argmax(back)]) if back.any() else math.nan
    s["backward_duration_s"] = float(back.sum() * dt)
    s["settling_time_s"] = ts
    s["final_error_m"] = float(kap[finite][-1]) if finite.any() else math.nan
    s["rms_error_m"] = float(np.sqrt(np.mean(kap[finite] ** 2))) if finite.any() else math.nan
    s["iae_m_s"] = float(np.sum(np.abs(kap[finite])) * dt)
    # the paper's J (eq. 28) accumulated over the run on the true state, with the weight each step used
    if input_weight is not None:
        s["closed_loop_cost"] = closed_loop_cost(spec.Rc, state, beta, input_weight)
    else:
        s["closed_loop_cost"] = math.nan
    s["max_abs_beta_rad"] = float(np.max(np.abs(b))) if b.size else math.nan
    s["tv_beta_rad"] = float(np.sum(np.abs(np.diff(b)))) if b.size > 1 else 0.0
    s["time_at_bound_s"] = float(np.sum(np.abs(b) >= spec.beta_max_rad * (1 - 1e-3)) * dt)
    s["min_altitude_m"] = float(np.min(alt[finite])) if finite.any() else math.nan
    s["max_abs_theta_rad"] = float(np.max(np.abs(th[np.isfinite(th)]))) if np.isfinite(th).any() else math.nan

    viol = np.zeros(kap.shape)
    if spec.pitch_max_rad is not None:
        viol = np.maximum(viol, np.nan_to_num(np.abs(th) - spec.pitch_max_rad, nan=0.0))
    if spec.altitude_min_m is not None:
        viol = np.maximum(viol, np.nan_to_num(spec.altitude_min_m - alt, nan=0.0))
    bounded = spec.pitch_max_rad is not None or spec.altitude_min_m is not None
    s["state_bound_violation_max"] = (float(viol.max()) if viol.size else 0.0) if bounded else math.nan
    s["state_bound_violation_time_s"] = float(np.sum(viol > 0) * dt) if bounded else math.nan
    s["qp_failures"] = int(np.sum(ran & (status != Status.SOLVED)))
    fl = np.zeros(0, dtype=np.int8) if est_flags is None else np.asarray(est_flags)
    s["measurements_rejected"] = int(np.sum((fl & FLAG_REJECTED) != 0))
    s["covariance_repairs"] = int(np.sum((fl & FLAG_REPAIRED) != 0))
    sol, stp = solve_time_s[ran], step_time_s[ran]
    for name, arr in (("solve_time", sol), ("step_time", stp)):
        s[f"{name}_median_ms"] = _pct(arr, 50) * 1e3
        s[f"{name}_p95_ms"] = _pct(arr, 95) * 1e3
        s[f"{name}_max_ms"] = _pct(arr, 100) * 1e3
    return s


def summarise_trajectory(tr, spec: MetricSpec) -> dict:
    """The summary of an in-memory :class:`~auvsim.loop.Trajectory`."""
    with np.errstate(over="ignore", invalid="ignore"):  # huge but finite states: inf figures, no warning
        return _summarise_trajectory(tr, spec)


def _summarise_trajectory(tr, spec: MetricSpec) -> dict:
    return summarise(tr.time_s, tr.state, tr.beta_rad, tr.status, tr.solve_time_s, tr.step_time_s,
                     tr.end_reason, tr.end_time_s, tr.end_detail, spec, tr.est_flags, tr.input_weight)


def format_value(key: str, value) -> str:
    """A summary figure as the table shows it, with its unit; NaN as '-'."""
    _, unit, fmt = FIELDS[key]
    if isinstance(value, float) and math.isnan(value):
        return "-"
    if fmt == "s":
        return str(value)
    text = format(value, fmt)
    return f"{text} {unit}" if unit and unit != "steps" else text
