"""One case in a worker process: its scenario built from the payload and run with the same loop
as ``auvsim run`` (:func:`auvsim.app.runner.simulate_scenario`); a case that raises becomes an
error result, never an exception of the worker. Run by the local pool (:mod:`.executors`) and on a
Dask cluster (:mod:`.dask_executor`)."""

from __future__ import annotations

import time
from pathlib import Path

from ...core.guest import PluginError
from ...scenario import scenario_from_dict


def run_case(payload: dict) -> dict:
    """Run one case; never raises (an exception becomes an error result)."""
    from ..runner import simulate_scenario

    t0 = time.perf_counter()
    out = {"key": payload["key"], "summary": None, "trajectory": None, "error": "", "wall_time_s": 0.0}
    try:
        sc = scenario_from_dict(payload["data"], payload["source"])
        tr, summary, _system = simulate_scenario(sc, Path(payload["base_dir"]), payload["source"])
        out["summary"] = summary
        out["reference_altitude_m"] = sc.reference.altitude_m
        out["beta_max_rad"] = sc.controller.beta_max_rad
        if not payload["summary_only"]:
            out["trajectory"] = tr
    except PluginError as exc:  # a plug-in failed: the line names it, the call and the step
        out["error"] = str(exc)
    except Exception as exc:  # noqa: BLE001 - a case that raises is a recorded result
        out["error"] = f"{type(exc).__name__}: {exc}"
    out["wall_time_s"] = time.perf_counter() - t0
    return out
