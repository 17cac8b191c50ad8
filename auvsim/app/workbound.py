"""The work bound: an estimate of what a run or a sweep costs, refused above a bound unless
``--allow-long`` is given, so that a typo (``substeps: 1000``, ``duration_s: 1e6``) cannot
occupy a machine for weeks.

Work is counted in *units*: control steps x horizon steps x SQP iterations (LTV) x plant
sub-steps, summed over the cases of a sweep. A paper run (1250 steps, horizon 30, one
iteration, 10 sub-steps) is 375,000 units and takes about one second; the bound
:data:`WORK_BOUND` is 10^10 units, some 27,000 paper runs (hours on a few cores).
"""

from __future__ import annotations

from ..core.errors import ScenarioError

WORK_BOUND = 10**10


def scenario_work(sc) -> int:
    """The work units of one validated scenario (see the module docstring)."""
    ctrl = sc.controller
    sqp = int(getattr(ctrl, "sqp_iterations", 1) or 1)  # a key of the models that re-linearise
    horizon = int(getattr(ctrl, "horizon_steps", 1) or 1)
    return int(sc.n_steps) * horizon * sqp * int(sc.simulation.substeps)


def check_work(sc, source: str, allow_long: bool, cases: int = 1, total: int | None = None) -> int:
    """Refuse (``ScenarioError``, exit 2) work above :data:`WORK_BOUND` unless ``allow_long``;
    ``sc`` is the scenario (for a sweep, its costliest case), ``total`` the sum over ``cases``
    cases (default: ``cases`` x the work of ``sc``). Returns the total."""
    one = scenario_work(sc)
    total = one * cases if total is None else total
    if total > WORK_BOUND and not allow_long:
        ctrl = sc.controller
        what = f"duration_s / dt_s = {sc.n_steps} steps"
        for key in ("horizon_steps", "sqp_iterations"):
            if hasattr(ctrl, key):
                what += f" x controller.{key} {getattr(ctrl, key)}"
        what += f" x simulation.substeps {sc.simulation.substeps}"
        if cases > 1:
            what += f", over {cases} cases"
        raise ScenarioError(
            [
                f"{source}: the estimated work, {total:.3g} units ({what}), is above the bound of "
                f"{WORK_BOUND:.0e} (about {total / 375_000 / 3600:.3g} hours of paper runs); "
                "give --allow-long to run it anyway"
            ]
        )
    return total
