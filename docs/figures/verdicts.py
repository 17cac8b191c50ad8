"""The verdict of every paper and DSRV scenario, by the oscillation measure before issue 33 (the
whole run's reversals of consecutive moves) and by today's (hunting cycles, judged over the last
20 s), with the figures each verdict rests on: the table of docs/reproduction.md's "Verdicts"
section. Runs the twelve scenarios of scenarios/paper and scenarios/dsrv (a minute or two).

    python docs/figures/verdicts.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import auvsim

sys.path.insert(0, str(Path(__file__).resolve().parent))
from oscillation_schedules import oscillation_before_issue_33  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SETS = ("paper", "dsrv")


def verdict_before(s: dict, before: float, limit: float) -> str:
    v = s["verdict"].removesuffix(", oscillating")
    return "converged, oscillating" if v == "converged" and before > limit else v


def rows() -> list[dict]:
    out = []
    for group in SETS:
        for p in sorted((ROOT / "scenarios" / group).glob("fig*.yaml")):
            sc = auvsim.load_scenario(p)
            res = auvsim.simulate(sc)
            s = res.summary
            before = oscillation_before_issue_33(res.trajectory.beta_rad, sc.controller.beta_max_rad)
            out.append(
                {
                    "scenario": f"{group}/{p.stem}",
                    "before": before,
                    "verdict_before": verdict_before(s, before, sc.metrics.oscillation_max_rad),
                    **s,
                }
            )
    return out


def main() -> None:
    print(
        "| scenario | oscillation before (whole run) | verdict before | transient | steady (last 20 s) | "
        "verdict | changed |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows():
        changed = "yes" if r["verdict"] != r["verdict_before"] else "no"
        print(
            f"| {r['scenario']} | {r['before']:.2f} | {r['verdict_before']} | {r['oscillation_transient_rad']:.2f} | "
            f"{r['oscillation_steady_rad']:.2f} | {r['verdict']} | {changed} |"
        )


if __name__ == "__main__":
    main()
