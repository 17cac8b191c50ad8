"""Each worker warms the simulator as it starts, so that its first case is as fast as the next.

A worker's first case used to take about 0.85 s against 0.01-0.02 s for the next ones
(measured on a 2-core AMD EPYC: fig. 5 at 25 s): loading the compiled kernels and the parts
of numba, scipy and the estimator that a closed loop first touches. Every new pool paid it in
each of its workers, which took about 1 s from a sweep's start to its first result even with
the forkserver running, and cost a fifth of a 400-case sweep of 25 s cases (issue 24, item 3).

This module is the last of the workers' preload list (:data:`.executors.WORKER_PRELOAD`): a
worker's initializer calls :func:`warm`, one short closed loop, :data:`.prebuild.BASE` (two control
periods of LTI, constant weight) with the vehicle of the sweep's first case (:func:`vehicle_of`:
its model's generated kernels; a sweep of a user's model does not load, nor compile into an empty
cache, the default vehicle's), which loads every part the cases share, while the sweep's parent
checks its cases (the pool starts first). Importing the module runs nothing. The warm-up changes
no result: the workers run the same compiled code, loaded before their first case instead of in
it, and the loop draws from its own seeded generators only.
"""

from __future__ import annotations

import contextlib
import json
import os

WARMED = False  # whether this process ran the warm-up (a worker)
VEHICLE_ENV = "AUVSIM_SWEEP_WARM_VEHICLE"  # the sweep's vehicle for the workers it starts (JSON)


@contextlib.contextmanager
def vehicle_of(case: dict, base_dir):
    """While the sweep starts its pool (:meth:`.executors.LocalExecutor.prepare` gives it to its
    workers' environment, and to every pool it starts later): the vehicle block,
    cruise speed and folder of the sweep's first case ``case`` (a scenario mapping), which the
    warm-up then runs."""
    keys = {k: case[k] for k in ("vehicle", "cruise_speed_mps") if k in case}
    before = os.environ.get(VEHICLE_ENV)
    try:
        os.environ[VEHICLE_ENV] = json.dumps({"keys": keys, "base_dir": str(base_dir)})
    except (TypeError, ValueError):  # a value JSON cannot carry: the default vehicle is warmed
        os.environ.pop(VEHICLE_ENV, None)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(VEHICLE_ENV, None)
        else:
            os.environ[VEHICLE_ENV] = before


def warm() -> None:
    """Run :data:`..prebuild.BASE` once. A failure is left to the workers: each then loads what
    it needs itself, as without the warm-up, and a case that fails records its own error."""
    global WARMED
    from ...loop.simulate import simulate
    from ...loop.system import build
    from ...scenario import scenario_from_dict
    from ..prebuild import scenario_data

    try:
        given = json.loads(os.environ.get(VEHICLE_ENV) or "{}")
        data = {**scenario_data({}), **given.get("keys", {})}
        simulate(build(scenario_from_dict(data, "auvsim.app.sweep.warm"), given.get("base_dir", ".")))
    except Exception:  # noqa: BLE001, S110 - an optimisation only (see above)
        return
    WARMED = True
