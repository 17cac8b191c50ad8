"""The paper's claims on the NPS DSRV (docs/reproduction.md, "The paper's study on the NPS DSRV"):
fig. 5's DSRV scenario (its seed) at the offsets -40 to 200 m every 10 m (250 s) and 300, 650 and
1,000 m (1,200 s), for LTI and LTV with the constant and the state-dependent weight, run in this
process; prints the claims table and every case's figures, with the rudder's travel after settling
and its largest cycle there (rainflow range) against the oscillation measure's noise floor. 112
runs, about 35 s (a minute or two on a loaded 2-core machine, the first numba compile included).

    python docs/figures/dsrv_claims.py
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import rainflow

import auvsim
from auvsim.results.metrics import OSCILLATION_NOISE_FLOOR

ROOT = Path(__file__).resolve().parents[2]
BASE = ROOT / "scenarios" / "dsrv" / "fig5_ltv_const_50m.yaml"
NEAR = [float(o) for o in range(-40, 201, 10)]
FAR = [300.0, 650.0, 1000.0]
FAR_DURATION_S = 1200.0
CONFIGS = [("lti", "constant"), ("ltv", "constant"), ("lti", "state_dependent"), ("ltv", "state_dependent")]
CONV = ("converged", "converged, oscillating")


def after_settling(time_s: np.ndarray, beta: np.ndarray, settling_s: float) -> tuple[float, float]:
    """The rudder's total variation from the settling time on and the largest range of the
    rainflow cycles of the whole run that start there (NaN, NaN for a run that did not settle)."""
    if math.isnan(settling_s):
        return math.nan, math.nan
    ok = np.isfinite(beta)
    t, b = time_s[ok], beta[ok]
    after = t >= settling_s
    tv = float(np.sum(np.abs(np.diff(b[after])))) if after.sum() > 1 else 0.0
    ranges = [c[0] for c in rainflow.extract_cycles(b.tolist()) if t[c[3]] >= settling_s]
    return tv, float(max(ranges, default=0.0))


@functools.lru_cache(maxsize=1)
def cases() -> dict:
    """(model, weight mode, offset) -> the run's summary, with ``tv_after_settling_rad`` and
    ``largest_cycle_after_settling_rad``; computed once per process."""
    base = auvsim.load_scenario(BASE)
    out = {}
    for model, mode in CONFIGS:
        for off in NEAR + FAR:
            ch = {"controller.model": model, "controller.weights.mode": mode, "initial.offset_m": off}
            if off in FAR:
                ch["duration_s"] = FAR_DURATION_S
            res = auvsim.simulate(auvsim.variant(base, ch))
            s = dict(res.summary)
            tr = res.trajectory
            s["tv_after_settling_rad"], s["largest_cycle_after_settling_rad"] = after_settling(
                tr.time_s, tr.beta_rad, s["settling_time_s"]
            )
            s["noise_floor_rad"] = OSCILLATION_NOISE_FLOOR * base.controller.beta_max_rad
            out[(model, mode, off)] = s
    return out


def _fig(s: dict) -> str:
    if s["verdict"] not in CONV:
        return s["verdict"]
    return (
        f"{s['verdict']} ({s['settling_time_s']:.1f} s; oscillation {s['oscillation_rad']:.2f} rad, "
        f"last 20 s {s['oscillation_steady_rad']:.2f}; TV {s['tv_beta_rad']:.2f} rad)"
    )


def _quiet(s: dict) -> str:
    """The rudder after settling: its travel and its largest cycle against the noise floor."""
    return (
        f"after settling TV {s['tv_after_settling_rad']:.2f} rad, largest cycle "
        f"{s['largest_cycle_after_settling_rad']:.3f} rad (noise floor {s['noise_floor_rad']:.3f})"
    )


def _region(res: dict, model: str, mode: str) -> str:
    """The converged offsets, a run of neighbours on the 10 m grid as 'a to b', then the far ones,
    and the offsets tried that did not converge."""
    conv = [o for o in NEAR + FAR if res[(model, mode, o)]["verdict"] in CONV]
    if not conv:
        return "none"
    parts, run = [], []
    for o in NEAR:
        if o in conv:
            run.append(o)
        elif run:
            parts.append(run)
            run = []
    if run:
        parts.append(run)
    words = [f"{r[0]:g} to {r[-1]:g}" if len(r) > 1 else f"{r[0]:g}" for r in parts]
    words += [f"{o:,g}" for o in FAR if o in conv]
    missed = [o for o in NEAR + FAR if o not in conv]
    return ", ".join(words) + " m" + (f" (not {', '.join(f'{o:,g}' for o in missed)} m)" if missed else "")


def claims(res: dict) -> list[tuple[str, str]]:
    c = lambda model, mode, off: res[(model, mode, off)]  # noqa: E731
    conv = lambda s: s["verdict"] in CONV  # noqa: E731
    f5, f6 = c("ltv", "constant", 50.0), c("ltv", "state_dependent", 50.0)
    sdw_osc = [o for o in NEAR + FAR if c("ltv", "state_dependent", o)["verdict"] == "converged, oscillating"]
    lti_all = all(conv(c("lti", "constant", o)) for o in NEAR + FAR)
    sdw_far = [o for o in FAR if not conv(c("ltv", "state_dependent", o))]

    def settle(s):
        return f"{s['settling_time_s']:,.1f} s" if conv(s) else s["verdict"]

    faster = [(o, settle(c("ltv", "state_dependent", o)), settle(c("ltv", "constant", o))) for o in (50.0, 100.0, *FAR)]
    return [
        (
            "fig. 2: LTI converges from 20 m",
            ("holds: " if conv(c("lti", "constant", 20.0)) else "fails: ") + _fig(c("lti", "constant", 20.0)),
        ),
        (
            "fig. 3: LTI fails from 50 m",
            ("fails: " if conv(c("lti", "constant", 50.0)) else "holds: ")
            + _fig(c("lti", "constant", 50.0))
            + ("; converges from every offset tried, -40 to 1,000 m" if lti_all else ""),
        ),
        (
            "fig. 4: LTV converges from 20 m",
            ("holds: " if conv(c("ltv", "constant", 20.0)) else "fails: ") + _fig(c("ltv", "constant", 20.0)),
        ),
        (
            "fig. 5: LTV constant weight converges from 50 m, input oscillates",
            (
                "converges, the oscillation "
                + ("holds" if f5["verdict"] == "converged, oscillating" else "fails")
                + ": "
                if conv(f5)
                else "fails: "
            )
            + _fig(f5)
            + "; "
            + _quiet(f5),
        ),
        (
            "fig. 6: LTV state-dependent weight from 50 m, no oscillation",
            ("holds: " if f6["verdict"] == "converged" else "fails: ") + _fig(f6) + "; " + _quiet(f6),
        ),
        (
            "fig. 7: same from 100 m",
            ("holds: " if c("ltv", "state_dependent", 100.0)["verdict"] == "converged" else "fails: ")
            + _fig(c("ltv", "state_dependent", 100.0)),
        ),
        (
            "conclusion: larger region of attraction (LTV state-dependent vs LTI constant), offsets converged",
            f"LTV state-dependent: {_region(res, 'ltv', 'state_dependent')}; LTI constant: "
            f"{_region(res, 'lti', 'constant')}",
        ),
        (
            "conclusion: no oscillation (LTV state-dependent, every converged offset)",
            "holds" if not sdw_osc else "fails at " + ", ".join(f"{o:g} m" for o in sdw_osc),
        ),
        (
            "conclusion: shorter convergence (LTV state-dependent vs constant)",
            "; ".join(f"{o:,g} m: {a} against {b}" for o, a, b in faster)
            + (
                f" (state-dependent not converged from {', '.join(f'{o:,g}' for o in sdw_far)} m in 1,200 s)"
                if sdw_far
                else ""
            ),
        ),
    ]


def main() -> None:
    res = cases()
    print("| claim (paper) | on the DSRV |")
    print("|---|---|")
    for claim, text in claims(res):
        print(f"| {claim} | {text} |")
    print()
    print(
        "| model | weight | offset m | verdict | settling s | oscillation rad | last 20 s | TV rad | "
        "TV after settling | largest cycle after settling |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for (model, mode, off), s in res.items():
        st = s["settling_time_s"]
        print(
            f"| {model} | {mode} | {off:g} | {s['verdict']} | {'-' if math.isnan(st) else format(st, '.1f')} | "
            f"{s['oscillation_rad']:.2f} | {s['oscillation_steady_rad']:.2f} | {s['tv_beta_rad']:.2f} | "
            f"{s['tv_after_settling_rad']:.2f} | {s['largest_cycle_after_settling_rad']:.3f} |"
        )


if __name__ == "__main__":
    main()
