"""The formulations side by side: LTI, LTV (1 and 3 linearisations per step), LTV with each
chatter remedy, and NMPC, on the paper's six scenarios and on a sweep over initial offsets.

    python benchmarks/formulations.py [--offsets -40:150:10] [--workers 2] [--markdown]

For each configuration and scenario: verdict, settling time, the paper's closed-loop cost J
(eq. 28 accumulated over the run on the true state), total variation of beta, and the median
and p95 wall time per control step. Then, per configuration, the region of attraction of the
sweep (fig. 5's scenario, offsets as given), and the ratio of NMPC's step time to LTV's and the
closed-loop cost gap. Needs CasADi for the NMPC rows (pip install 'auvsim[nmpc]').
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import tempfile
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_lines  # noqa: E402

from auvsim.app.runner import simulate_scenario  # noqa: E402
from auvsim.app.sweep import LocalExecutor, SweepSpec, roa_table_rows, run_sweep  # noqa: E402
from auvsim.scenario import scenario_from_dict  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAPER = sorted((ROOT / "scenarios/paper").glob("fig*.yaml"))

CONFIGS = {
    "LTI": {"model": "lti"},
    "LTV": {"model": "ltv"},
    "LTV K=3": {"model": "ltv", "sqp_iterations": 3},
    "LTV dbeta=100": {"model": "ltv", "weights": {"dbeta": 100.0}},
    "LTV rate 0.5 rad/s": {"model": "ltv", "beta_rate_max_radps": 0.5},
    "LTV trust 0.1 rad": {"model": "ltv", "ltv": {"trust_region_rad": 0.1}},
    "LTV free response": {"model": "ltv", "ltv": {"linearise_about": "free_response"}},
    "NMPC": {"model": "nmpc"},
}


def apply(base: dict, cfg: dict) -> dict:
    d = copy.deepcopy(base)
    # whole runs, as the table was made: J and TV over the scenario's duration (a sweep's runs
    # otherwise stop once decided, issue 36)
    d.setdefault("simulation", {}).setdefault("stop_when_decided", False)
    c = d["controller"]
    for k, v in cfg.items():
        if isinstance(v, dict):
            c.setdefault(k, {}).update(v)
        else:
            c[k] = v
    return d


def fmt(v, f=".1f"):
    return "-" if v is None or v != v else format(v, f)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--offsets", default="-40:150:10")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--configs", default=",".join(CONFIGS))
    args = ap.parse_args()
    names = [n for n in args.configs.split(",") if n]
    try:
        import casadi  # noqa: F401
    except ImportError:
        names = [n for n in names if n != "NMPC"]
        print("(CasADi not installed: NMPC skipped)")
    for line in machine_lines():
        print(line)
    print()
    print(
        "| scenario | configuration | verdict | settling [s] | J | TV beta [rad] | step median [ms] | step p95 [ms] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    per_cfg: dict[str, list[dict]] = {n: [] for n in names}
    for path in PAPER:
        base = yaml.safe_load(path.read_text())
        for n in names:
            sc = scenario_from_dict(apply(base, CONFIGS[n]), str(path))
            _, s, _ = simulate_scenario(sc, path.parent, str(path))
            per_cfg[n].append(s)
            print(
                f"| {path.stem} | {n} | {s['verdict']} | {fmt(s['settling_time_s'])} "
                f"| {fmt(s['closed_loop_cost'], '.4g')} | {fmt(s['tv_beta_rad'])} "
                f"| {fmt(s['step_time_median_ms'], '.3f')} | {fmt(s['step_time_p95_ms'], '.3f')} |"
            )
    print()
    base_path = ROOT / "scenarios/paper/fig5_ltv_const_50m.yaml"
    base = yaml.safe_load(base_path.read_text())
    from auvsim.app.sweep import OFFSET_KEY, parse_offsets

    offsets = parse_offsets(args.offsets)
    print(f"sweep of fig5's scenario over offsets {args.offsets} m ({len(offsets)} offsets per configuration):")
    print(
        "| configuration | region [m] | converged | median settling [s] | median J | median TV [rad] "
        "| median step [ms] |"
    )
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for n in names:
            spec = SweepSpec(
                str(base_path),
                base_path.read_text(),
                apply(base, CONFIGS[n]),
                base_path.parent,
                {OFFSET_KEY: offsets},
                1,
            )
            state = run_sweep(
                spec,
                Path(tmp) / f"{len(n)}-{abs(hash(n))}.h5",
                LocalExecutor(args.workers),
                summary_only=True,
                resume=False,
                force=True,
                refine=False,
            )
            (e,) = roa_table_rows(state)
            g = e["roa_grid"]
            conv = [r.summary for r in state.rows.values() if r.verdict == "converged"]

            def med(k, conv=conv):
                return statistics.median([s[k] for s in conv]) if conv else float("nan")

            steps = statistics.median([r.summary["step_time_median_ms"] for r in state.rows.values() if r.summary])
            print(
                f"| {n} | {'none' if g is None else f'[{g[0]:g}, {g[1]:g}]'} "
                f"| {len(conv)}/{len(state.rows)} "
                f"| {fmt(med('settling_time_s'))} | {fmt(med('closed_loop_cost'), '.4g')} | {fmt(med('tv_beta_rad'))} "
                f"| {steps:.3f} |"
            )
    if "NMPC" in per_cfg and "LTV" in per_cfg:
        print()
        print(
            "NMPC against LTV (K = 1), per paper scenario: step-time ratio (medians) and closed-loop cost gap "
            "(J_LTV - J_NMPC) / J_NMPC:"
        )
        for path, sn, sl in zip(PAPER, per_cfg["NMPC"], per_cfg["LTV"]):
            ratio = sn["step_time_median_ms"] / sl["step_time_median_ms"]
            gap = (sl["closed_loop_cost"] - sn["closed_loop_cost"]) / sn["closed_loop_cost"]
            print(
                f"  {path.stem}: NMPC / LTV step time = {ratio:.1f}; cost gap = {gap * 100:+.1f} % "
                f"(NMPC {sn['verdict']}, LTV {sl['verdict']})"
            )


if __name__ == "__main__":
    main()
