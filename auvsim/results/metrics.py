"""Summary figures and the verdict of one run, computed from its records.

Works on plain arrays, so that it serves a run in memory and a run read back
from HDF5 alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..estimation.flags import FLAG_REJECTED, FLAG_REPAIRED
from ..mpc.base import Status
from ..mpc.cost import closed_loop_cost
from ..vehicle.state import IK, ITH

# key -> (label, unit, format)
FIELDS: dict[str, tuple[str, str, str]] = {
    "verdict": ("verdict", "", "s"),
    "verdict_rule": ("rule", "", "s"),
    "reliability": ("reliability", "", "s"),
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
    "oscillation_rad": ("input oscillation (rudder travel in hunting cycles), whole run", "rad", ".2f"),
    "oscillation_transient_rad": ("  before the judged window (transient)", "rad", ".2f"),
    "oscillation_steady_rad": ("  in the judged window (steady part: the last 20 s)", "rad", ".2f"),
    "oscillation_window_start_s": ("  judged window from", "s", ".1f"),
    "time_at_bound_s": ("time at the beta bound", "s", ".1f"),
    "min_altitude_m": ("min altitude", "m", ".2f"),
    "max_abs_theta_rad": ("max |theta|", "rad", ".3f"),
    "state_bound_violation_max": ("max state-bound violation (- = no bounds)", "rad or m", ".3g"),
    "state_bound_violation_time_s": ("time violating state bounds", "s", ".1f"),
    "qp_failures": ("QP failures", "steps", "d"),
    "qp_failure_share": ("  share of control steps", "", ".1%"),
    "measurements_rejected": ("measurements rejected (gate or not finite)", "steps", "d"),
    "rejected_share": ("  share of measurement updates", "", ".1%"),
    "covariance_repairs": ("EKF covariance repairs", "steps", "d"),
    "nees_mean_transient": (
        "mean NEES, transient (95 % band per step: chi-square, one degree per state)",
        "",
        ".3g",
    ),  # the table adds the run's band: label(key, n_states)
    "nees_mean_cruise": ("mean NEES, cruise", "", ".3g"),
    "nees_in_band_share": ("share of steps with NEES in its 95 % band", "", ".2f"),
    "estimator_check": ("estimator consistency (NEES of the states that carry noise)", "", "s"),
    "nees_noise_mean_transient": ("  their mean NEES, transient", "", ".3g"),
    "nees_noise_mean_cruise": ("  their mean NEES, cruise", "", ".3g"),
    "nis_mean": ("mean NIS (normalised innovation squared)", "", ".3g"),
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
    oscillation_max_rad: float = 1.0
    transient_s: float = 60.0
    initial_offset_m: float = math.nan

    @classmethod
    def from_scenario(cls, sc) -> MetricSpec:
        """The metric settings of a validated scenario."""
        sb = sc.controller.state_bounds
        return cls(
            sc.dt_s,
            sc.n_steps * sc.dt_s,
            sc.reference.altitude_m,
            sc.controller.beta_max_rad,
            sc.metrics.settle_band_m,
            sc.metrics.hold_s,
            sb.pitch_max_rad,
            sb.altitude_min_m,
            sc.controller.weights.Rc,
            sc.metrics.oscillation_max_rad,
            sc.metrics.transient_s,
            sc.initial.offset_m,
        )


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


CONVERGED = ("converged", "converged, oscillating")
UNRELIABLE = "unreliable"
QP_FAILURE_MAX_SHARE = 0.05  # more failed QPs than this share of the control steps: the run means nothing
REJECTED_MAX_SHARE = 0.20  # more rejected measurements than this share of the updates: the estimate means nothing


def is_converged(verdict: str) -> bool:
    """True for both converged verdicts (smooth or oscillating): the region of attraction."""
    return verdict in CONVERGED


OSCILLATION_NOISE_FLOOR = 0.2  # of beta_max: a rudder cycle whose range is not above it is noise
HUNTING_HALF_PERIOD_S = 5.0  # a rudder half-cycle (one extreme to the next) this short or shorter is hunting
OSCILLATION_WINDOW_S = 20.0  # the verdict judges the input over the last this many seconds of the run


def hunting_cycles(beta: np.ndarray, beta_max: float, dt_s: float) -> list[tuple[float, float, int, int]]:
    """The rudder's hunting cycles: the rainflow cycles (ASTM E1049, the ``rainflow`` package) of
    ``beta`` whose range exceeds ``OSCILLATION_NOISE_FLOOR * beta_max``, whose half-period (the time
    from one of its extremes to the other) is at most :data:`HUNTING_HALF_PERIOD_S`, and which are
    not alone: another such cycle has an extreme within that time of one of its own (the rudder
    turns back; a single fast move, a step or a kick, is a manoeuvre). As ``(range [rad], count,
    i_start, i_end)``: count 1 for a closed cycle, 0.5 for a half-cycle, the indices those of the
    extremes in ``beta`` with its NaN entries dropped. An extreme is dated as rainflow dates it, at
    the last sample of a hold (so a half-cycle's time includes the hold at its far end), except the
    signal's first and last samples, which rainflow takes as extremes: the first is dated where the
    signal first leaves its initial value and the last where it reaches its final value (a rest
    before the first move or after the last is no part of a cycle)."""
    import rainflow

    b = beta[np.isfinite(beta)]
    if b.size < 2:
        return []
    moved = np.flatnonzero(b != b[0])
    if moved.size == 0:
        return []
    first, last = int(moved[0]) - 1, int(np.flatnonzero(b != b[-1])[-1]) + 1
    floor = OSCILLATION_NOISE_FLOOR * beta_max
    longest = HUNTING_HALF_PERIOD_S / dt_s + 1e-9
    n = b.size - 1
    cycles = (
        (float(r), float(c), first if i0 == 0 else int(i0), last if i1 == n else int(i1))
        for r, _mean, c, i0, i1 in rainflow.extract_cycles(b.tolist())
    )
    short = [cy for cy in cycles if cy[0] > floor and (cy[3] - cy[2]) <= longest]
    if len(short) < 2:
        return []
    ends = np.array([(i, k) for k, (_r, _c, i0, i1) in enumerate(short) for i in (i0, i1)])
    ends = ends[np.argsort(ends[:, 0], kind="stable")]
    near = np.zeros(len(short), dtype=bool)
    for lag in (1, 2):  # each cycle has two extremes: another cycle's nearest is at most two places away
        gap = ends[lag:, 0] - ends[:-lag, 0]
        other = (ends[lag:, 1] != ends[:-lag, 1]) & (gap <= longest)
        near[ends[lag:, 1][other]] = True
        near[ends[:-lag, 1][other]] = True
    return [c for c, keep in zip(short, near) if keep]


def oscillation(beta: np.ndarray, beta_max: float, dt_s: float) -> float:
    """Input oscillation [rad]: the rudder's travel in hunting, the sum over
    :func:`hunting_cycles` of twice the range of a closed cycle and the range of a half-cycle. A
    limit cycle scores its whole travel whatever its hold time (a +-0.5 rad square wave held 2
    steps: 1 rad per 0.4 s); sensor-scale noise cycles under the noise floor (white noise of
    10 mrad std: 0), a manoeuvre's half-cycles take longer than the hunting time scale (a 40 s
    sine, one up-down sweep, a step: 0). NaN entries are skipped. docs/model.md has the definition
    and why each constant sits where it does."""
    return float(sum(2.0 * c * r for r, c, _i0, _i1 in hunting_cycles(beta, beta_max, dt_s)))


def oscillation_figures(
    time_s: np.ndarray,
    beta: np.ndarray,
    beta_max: float,
    dt_s: float,
    end_time_s: float,
    window_s: float = OSCILLATION_WINDOW_S,
) -> dict:
    """The input oscillation over the whole run, over the judged window (the last ``window_s``
    seconds before ``end_time_s``, the steady part of a converged run) and before it (the
    transient), each counted on its own samples, and the window's start time."""
    ok = np.isfinite(beta)
    t, b = time_s[ok], beta[ok]
    start = max(float(t[0]) if t.size else 0.0, end_time_s - window_s)
    steady = t >= start - 1e-9 * max(1.0, abs(start))
    return {
        "oscillation_rad": oscillation(b, beta_max, dt_s),
        "oscillation_transient_rad": oscillation(b[~steady], beta_max, dt_s),
        "oscillation_steady_rad": oscillation(b[steady], beta_max, dt_s),
        "oscillation_window_start_s": start,
    }


def nees_figures(
    time_s: np.ndarray, nees: np.ndarray | None, nis: np.ndarray | None, transient_s: float, n_states: int = 6
) -> dict:
    """Mean NEES in the transient (t < ``transient_s``) and in cruise, the share of steps whose
    NEES lies in the two-sided 95 % chi-square band of ``n_states`` degrees of freedom, and the
    mean NIS; NaN without an estimator."""
    out = {
        "nees_mean_transient": math.nan,
        "nees_mean_cruise": math.nan,
        "nees_in_band_share": math.nan,
        "nis_mean": math.nan,
    }
    if nees is None or not np.isfinite(nees).any():
        return out
    from ..core.chi2 import chi2_ppf

    ok = np.isfinite(nees)
    lo, hi = chi2_ppf([0.025, 0.975], n_states)
    for key, sel in (("nees_mean_transient", time_s < transient_s), ("nees_mean_cruise", time_s >= transient_s)):
        v = nees[ok & sel]
        out[key] = float(np.mean(v)) if v.size else math.nan
    out["nees_in_band_share"] = float(np.mean((nees[ok] >= lo) & (nees[ok] <= hi)))
    if nis is not None and np.isfinite(nis).any():
        out["nis_mean"] = float(np.nanmean(nis))
    return out


NEES_BAND_SHARE_MIN = 0.75  # a consistent filter keeps its NEES in its 95 % band in 95 % of the steps


def consistency_figures(time_s: np.ndarray, nees_noise: np.ndarray | None, names, transient_s: float) -> dict:
    """The NEES of the states that carry noise (``names``, their full covariance block): its mean in
    the transient and in cruise and the verdict ``estimator_check``: "consistent" when it lies in its
    95 % chi-square band (one degree per state) in at least :data:`NEES_BAND_SHARE_MIN` of the steps
    of both the transient and the cruise, else "inconsistent", naming the part and the share; "-"
    without an estimator."""
    out = {"estimator_check": "-", "nees_noise_mean_transient": math.nan, "nees_noise_mean_cruise": math.nan}
    if nees_noise is None or not names or not np.isfinite(nees_noise).any():
        return out
    from ..core.chi2 import chi2_ppf

    m = len(names)
    lo, hi = (float(v) for v in chi2_ppf([0.025, 0.975], m))
    ok = np.isfinite(nees_noise)
    shares = {}
    for part, sel in (("transient", time_s < transient_s), ("cruise", time_s >= transient_s)):
        v = nees_noise[ok & sel]
        out[f"nees_noise_mean_{part}"] = float(np.mean(v)) if v.size else math.nan
        if v.size:
            shares[part] = float(np.mean((v >= lo) & (v <= hi)))
    states = ", ".join(names)
    band = f"95 % band {lo:.2f}-{hi:.2f}, {m} states"
    bad = [(p, s) for p, s in shares.items() if s < NEES_BAND_SHARE_MIN]
    if bad:
        out["estimator_check"] = (
            "inconsistent: NEES of "
            + states
            + " in its band "
            + ", ".join(f"{s:.0%} of the {p}" for p, s in bad)
            + f" ({band}; a consistent filter: 95 %)"
        )
    else:
        out["estimator_check"] = (
            f"consistent ({states}: in band "
            + ", ".join(f"{s:.0%} of the {p}" for p, s in shares.items())
            + f"; {band})"
        )
    return out


def summarise(
    time_s,
    state,
    beta,
    status,
    solve_time_s,
    step_time_s,
    end_reason: str,
    end_time_s: float,
    end_detail: str,
    spec: MetricSpec,
    est_flags=None,
    input_weight=None,
    nees=None,
    nis=None,
    nees_noise=None,
    noise_states=(),
) -> dict:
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
    osc = oscillation_figures(
        np.asarray(time_s, dtype=float)[: len(beta)],
        np.asarray(beta, dtype=float),
        spec.beta_max_rad,
        dt,
        float(end_time_s),
    )
    if end_reason != "completed":
        verdict = end_reason
        rule = {
            "diverged": "state non-finite, outside the sane range, or |theta| > pi",
            "collision": "altitude reached 0 m",
            "stalled": "surge speed fell below 0.05 m/s",
        }[end_reason]
    else:
        ok = math.isfinite(ts) and ts <= spec.duration_s - spec.hold_s
        verdict = "converged" if ok else "not converged"
        rule = (
            f"|tracking error| <= {spec.settle_band_m:g} m from the settling time to the end, "
            f"settled at least {spec.hold_s:g} s before the end"
        )
        if ok and osc["oscillation_steady_rad"] > spec.oscillation_max_rad:
            verdict = "converged, oscillating"
            rule += (
                f"; oscillating: input oscillation over the last {OSCILLATION_WINDOW_S:g} s "
                f"> {spec.oscillation_max_rad:g} rad"
            )
    s["verdict"] = verdict
    s["verdict_rule"] = rule
    s["end_detail"] = end_detail or "ran for the whole duration"
    s["end_time_s"] = float(end_time_s)

    back = np.abs(np.mod(th + math.pi, 2 * math.pi) - math.pi) > math.pi / 2  # the heading, pitch modulo 2 pi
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
    s.update(osc)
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
    _reliability(s, spec, int(np.sum(ran)), int(np.sum(ran)) if fl.size else 0)
    s.update(nees_figures(time_s, nees, nis, spec.transient_s, state.shape[1] if state.ndim == 2 else 6))
    s.update(consistency_figures(time_s, nees_noise, noise_states, spec.transient_s))
    sol, stp = solve_time_s[ran], step_time_s[ran]
    for name, arr in (("solve_time", sol), ("step_time", stp)):
        s[f"{name}_median_ms"] = _pct(arr, 50) * 1e3
        s[f"{name}_p95_ms"] = _pct(arr, 95) * 1e3
        s[f"{name}_max_ms"] = _pct(arr, 100) * 1e3
    return s


def _reliability(s: dict, spec: MetricSpec, n_ran: int, n_updates: int) -> None:
    """The shares of failed QPs and rejected measurements, the ``reliability`` text, and the
    verdict ``unreliable`` for a completed run past either limit (a run stopped by a physical
    event keeps its verdict; ``reliability`` says it too). A vacuous verdict rule (the settle
    band holds the initial offset, or the hold is not shorter than the run) is flagged in
    ``reliability`` ("vacuous (...)") and leaves the verdict as it is."""
    qp = s["qp_failures"] / n_ran if n_ran else math.nan
    rej = s["measurements_rejected"] / n_updates if n_updates else math.nan
    s["qp_failure_share"], s["rejected_share"] = float(qp), float(rej)
    bad = []
    if qp > QP_FAILURE_MAX_SHARE:
        bad.append(f"QP failures {qp:.0%} of steps > {QP_FAILURE_MAX_SHARE:.0%}")
    if rej > REJECTED_MAX_SHARE:
        bad.append(f"measurements rejected {rej:.0%} > {REJECTED_MAX_SHARE:.0%}")
    vacuous = []
    off = spec.initial_offset_m
    if math.isfinite(off) and off != 0 and spec.settle_band_m >= abs(off):
        vacuous.append(f"settle band {spec.settle_band_m:g} m >= |initial offset| {abs(off):g} m")
    if spec.hold_s >= spec.duration_s:
        vacuous.append(f"hold {spec.hold_s:g} s >= duration {spec.duration_s:g} s: never converged")
    parts = []
    if bad:
        parts.append(f"unreliable ({'; '.join(bad)})")
        if s["verdict"] in (*CONVERGED, "not converged"):
            s["verdict"] = UNRELIABLE
            s["verdict_rule"] += (
                f"; unreliable: QP failures > {QP_FAILURE_MAX_SHARE:.0%} of the steps or rejected "
                f"measurements > {REJECTED_MAX_SHARE:.0%} of the updates"
            )
    if vacuous:
        parts.append(f"vacuous ({'; '.join(vacuous)})")
    s["reliability"] = ", ".join(parts) or "reliable"


def summarise_trajectory(tr, spec: MetricSpec) -> dict:
    """The summary of an in-memory :class:`~auvsim.loop.simulate.Trajectory`."""
    with np.errstate(over="ignore", invalid="ignore"):  # huge but finite states: inf figures, no warning
        return _summarise_trajectory(tr, spec)


def _summarise_trajectory(tr, spec: MetricSpec) -> dict:
    return summarise(
        tr.time_s,
        tr.state,
        tr.beta_rad,
        tr.status,
        tr.solve_time_s,
        tr.step_time_s,
        tr.end_reason,
        tr.end_time_s,
        tr.end_detail,
        spec,
        tr.est_flags,
        tr.input_weight,
        tr.nees,
        tr.nis,
        getattr(tr, "nees_noise_states", None),
        getattr(tr, "noise_states", ()),
    )


def label(key: str, n_states: int | None = None) -> str:
    """The label of a summary figure; the NEES's with the 95 % band of a run of ``n_states`` states
    (its model's state count: 6 for the paper's vehicle, 8 for the DSRV)."""
    text = FIELDS[key][0]
    if key == "nees_mean_transient" and n_states:
        from ..core.chi2 import chi2_ppf

        lo, hi = (float(v) for v in chi2_ppf([0.025, 0.975], int(n_states)))
        text = text[:-1] + f"; {int(n_states)} states {lo:.2f}-{hi:.2f})"
    return text


def format_value(key: str, value) -> str:
    """A summary figure as the table shows it, with its unit; NaN as '-'."""
    _, unit, fmt = FIELDS[key]
    if isinstance(value, float) and math.isnan(value):
        return "-"
    if fmt == "s":
        return str(value)
    text = format(value, fmt)
    return f"{text} {unit}" if unit and unit != "steps" else text
