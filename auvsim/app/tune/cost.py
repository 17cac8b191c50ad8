"""The cost of ``auvsim tune`` up front (``--dry-run``): how many cases a trial runs (its grid and
the bisection of its region's edges) and what the study should take on this machine, its trials
a batch at a time (:mod:`.trials`) on the workers, at a case's cost timed here now or, for
``--resume``, the study's own finished trials."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from .spec import TuneSpec
from .study import batch_of, load_study

# the share of its duration a case of a tune simulates, its runs stopping once decided: measured on
# fig. 7's tune (docs/tune.md: trials of 27 cases of 250 s simulated 4349-5442 s, 64-81 %); the
# cases above the region run their whole duration, the converged ones stop
SIMULATED_SHARE = 0.75
CALIBRATION_SHARE = 0.2  # the dry run times a run of the scenario over this share of its duration
START_S = 12.0  # the command's start (its imports, the forkserver's warm-up, the first pool), measured


def time_a_case(spec: TuneSpec) -> float:
    """The wall time of one whole case of ``spec`` on this machine now: a run of the scenario with its
    own values over :data:`CALIBRATION_SHARE` of its duration, timed the second time (the first
    builds and warms what every worker has warm), scaled to the whole duration."""
    from ...scenario import scenario_from_dict
    from ..runner import simulate_scenario

    data = spec.scenario_with({p.key: spec.own_values.get(p.key) for p in spec.params})
    full = float(data.get("duration_s", 0.0) or 0.0)
    data["duration_s"] = max(float(data.get("dt_s", 0.2)) * 10, CALIBRATION_SHARE * full)
    sc = scenario_from_dict(data, spec.source)
    simulate_scenario(sc, spec.base_dir, spec.source)
    t0 = time.perf_counter()
    simulate_scenario(sc, spec.base_dir, spec.source)
    return (time.perf_counter() - t0) * full / data["duration_s"]


def batch_slots(grid: int, rounds: int, trials: int, workers: int) -> int:
    """Case times that ``trials`` trials run at once take on ``workers``: their grids side by side,
    then each bisection round (up to two cases per trial) side by side."""
    w = max(1, workers)
    return math.ceil(trials * grid / w) + rounds * math.ceil(2 * trials / w)


def cost_estimate(spec: TuneSpec, workers: int, path: Path | None = None, case_s: float | None = None) -> dict:
    """How many cases a trial costs and what the study should take: the grid (the offsets, with
    the scenario's own) and the bisection of the region's two edges to the resolution (one case
    per edge per round, the rounds one after the other), the trials a batch at a time
    (:func:`.study.batch_of`), at the cost of a case: for ``--resume`` the mean of the study's
    finished trials (each one's wall time shared with the trials of its batch), else one run timed
    on this machine now (:func:`time_a_case`, or ``case_s``) times :data:`SIMULATED_SHARE`."""
    from ..sweep import validate_cases
    from ..sweep.spec import expand
    from .trials import sweep_spec

    sweep = sweep_spec(spec, {p.key: spec.own_values.get(p.key) for p in spec.params})
    cases = expand(sweep)
    validate_cases(sweep, cases)
    offs = spec.offsets_of_trial()
    widest = max(b - a for a, b in zip(offs, offs[1:]))
    rounds = max(0, math.ceil(math.log2(widest / spec.resolution_m))) if widest > spec.resolution_m else 0
    batch = batch_of(spec)
    out = {
        "grid_cases": len(cases),
        "refine_cases": 2 * rounds,
        "cases_per_trial": len(cases) + 2 * rounds,
        "batch": batch,
    }
    remaining = spec.trials
    if path is not None and path.exists():
        try:
            study = load_study(path)
        except Exception:  # noqa: BLE001 - a file that is no study: --resume will say so; estimate afresh
            study = None
        if study is not None:
            trials = study.get_trials(deepcopy=False)
            timed = [t for t in trials if "wall_time_s" in t.user_attrs and "cases" in t.user_attrs]
            remaining = max(0, spec.trials - sum(t.state.is_finished() for t in trials))
            if timed:
                trial_s = float(
                    np.mean([t.user_attrs["wall_time_s"] / t.user_attrs.get("batch_trials", 1) for t in timed])
                )
                return {
                    **out,
                    "trial_s": trial_s,
                    "trials": remaining,
                    "total_s": START_S + trial_s * remaining,
                    "basis": f"the mean of the study's {len(timed)} finished trials, each sharing its batch's time",
                }
    one = time_a_case(spec) if case_s is None else case_s
    per_case_s = one * SIMULATED_SHARE
    full, last = divmod(remaining, batch)
    slots = full * batch_slots(len(cases), rounds, batch, workers) + (
        batch_slots(len(cases), rounds, last, workers) if last else 0
    )
    total_s = START_S + per_case_s * slots
    return {
        **out,
        "trial_s": per_case_s
        * batch_slots(len(cases), rounds, min(batch, max(1, remaining)), workers)
        / min(batch, max(1, remaining)),
        "trials": remaining,
        "total_s": total_s,
        "basis": (
            f"a run of the scenario timed here now, {one:.2f} s for its {spec.base.get('duration_s')} s, "
            f"{SIMULATED_SHARE:.0%} of which a case simulates on average (runs stop once decided), "
            f"{slots} case times for {remaining} trials {batch} at a time on {workers} workers, "
            f"and {START_S:g} s to start"
        ),
    }
