"""The DSRV's filter on the six DSRV paper scenarios (docs/reproduction.md, "The DSRV's filter, as
its runs' own check reports it"), each scenario file run as shipped (the paper's Euler filter) and
with the RK4 filter. Prints three tables: the shipped runs' verdicts; what each run's own
estimator_check says, with the share of transient and cruise steps whose block NEES (the states
that carry noise, their full covariance block) lies in its 95 % band and the shares below and
above it, the mean block NEES, the mean NEES of all states in cruise and the rejected readings;
and, per state of the block, the mean normalised squared error e_i^2 / P_ii in cruise (which
states make the block NEES small). 12 runs, about 15 s (a minute on a loaded 2-core machine,
the first numba compile included).

    python docs/figures/dsrv_filter.py
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

import auvsim
from auvsim.core.chi2 import chi2_ppf

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = tuple(sorted((ROOT / "scenarios" / "dsrv").glob("fig*.yaml")))
DISCRETISATIONS = ("euler", "rk4")  # euler: the scenario files' own (the paper's filter)


def shares(time_s: np.ndarray, nees: np.ndarray, m: int, transient_s: float) -> dict:
    """Per part (transient, cruise): the shares of the steps whose NEES is below, in and above its
    95 % band of ``m`` degrees of freedom (the band estimator_check uses)."""
    lo, hi = (float(v) for v in chi2_ppf([0.025, 0.975], m))
    ok = np.isfinite(nees)
    out = {"band": (lo, hi)}
    for part, sel in (("transient", time_s < transient_s), ("cruise", time_s >= transient_s)):
        v = nees[ok & sel]
        out[part] = (float(np.mean(v < lo)), float(np.mean((v >= lo) & (v <= hi))), float(np.mean(v > hi)))
    return out


def per_state(tr, transient_s: float) -> dict:
    """The mean over the cruise of each block state's normalised squared error e_i^2 / P_ii (1 for
    a consistent filter)."""
    nx = tr.estimate.shape[1]
    cruise = tr.time_s >= transient_s
    e2 = (tr.estimate[cruise] - tr.state[cruise, :nx]) ** 2 / tr.covariance_diag[cruise]
    return {s: float(np.nanmean(e2[:, tr.state_names.index(s)])) for s in tr.noise_states}


@functools.lru_cache(maxsize=1)
def rows() -> tuple[dict, ...]:
    """Every (scenario, filter) run's figures, computed once per process (the docs' tables and
    tests/test_dsrv_filter.py share them)."""
    out = []
    for p in SCENARIOS:
        for disc in DISCRETISATIONS:
            sc = auvsim.variant(auvsim.load_scenario(p), {"estimator.discretisation": disc})
            res = auvsim.simulate(sc)
            s, tr = res.summary, res.trajectory
            sh = shares(tr.time_s, tr.nees_noise_states, len(tr.noise_states), sc.metrics.transient_s)
            out.append(
                {
                    "scenario": p.stem,
                    "filter": disc,
                    "summary": s,
                    "check": s["estimator_check"].split(" ")[0].rstrip(":"),
                    "text": s["estimator_check"],
                    "states": tr.noise_states,
                    **sh,
                    "per_state": per_state(tr, sc.metrics.transient_s),
                    "nees_cruise": s["nees_mean_cruise"],
                    "noise_transient": s["nees_noise_mean_transient"],
                    "noise_cruise": s["nees_noise_mean_cruise"],
                    "rejected": s["measurements_rejected"],
                }
            )
    return tuple(out)


def _pct(t: tuple) -> str:
    below, inside, above = (100 * v for v in t)
    return f"{inside:.0f} % ({below:.0f} / {above:.0f})"


def main() -> None:
    rs = rows()
    print(
        "| scenario file (its seed, the paper's Euler filter) | verdict | settling [s] | oscillation, whole run "
        "[rad] | last 20 s | TV beta [rad] | readings rejected |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rs:
        if r["filter"] != "euler":
            continue
        s = r["summary"]
        st = s["settling_time_s"]
        print(
            f"| {r['scenario']} | {s['verdict']} | {'-' if math.isnan(st) else format(st, '.1f')} | "
            f"{s['oscillation_rad']:.2f} | {s['oscillation_steady_rad']:.2f} | {s['tv_beta_rad']:.2f} | "
            f"{r['rejected']} |"
        )
    print()
    print(
        "| scenario | filter | estimator_check | block NEES in band, transient (below / above) | cruise | "
        "block NEES mean, transient | cruise | NEES (all states) mean, cruise | rejected |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rs:
        print(
            f"| {r['scenario']} | {r['filter']} | {r['check']} | {_pct(r['transient'])} | {_pct(r['cruise'])} | "
            f"{r['noise_transient']:.3g} | {r['noise_cruise']:.3g} | {r['nees_cruise']:.3g} | {r['rejected']} |"
        )
    lo, hi = rs[0]["band"]
    states = rs[0]["states"]
    print(f"\nBlock: {', '.join(states)} ({len(states)} states), 95 % band {lo:.2f}-{hi:.2f}.\n")
    print("| scenario | filter | " + " | ".join(states) + " |")
    print("|---|---|" + "---|" * len(states))
    for r in rs:
        print(f"| {r['scenario']} | {r['filter']} | " + " | ".join(f"{r['per_state'][s]:.3f}" for s in states) + " |")


if __name__ == "__main__":
    main()
