"""One scenario to one result: build, simulate, summarise (shared by run and sweep), and write."""

from __future__ import annotations

from pathlib import Path

from .loop import simulate
from .metrics import MetricSpec, summarise_trajectory
from .results import check_output_path
from .system import build


def simulate_scenario(sc, base_dir: Path, source: str, progress=None, system=None):
    """Run a validated scenario (on ``system`` if it is built already); return the trajectory,
    its summary and the system."""
    system = build(sc, base_dir, source) if system is None else system
    tr = simulate(system, progress=progress)
    return tr, summarise_trajectory(tr, MetricSpec.from_scenario(sc)), system


def run_scenario_file(path: Path, output: Path | None, force: bool, progress_console=None):
    """Return the summary (with ``_name``) and the output path. Raises domain errors on bad input.
    The library API underneath: :func:`auvsim.api.load_scenario`, ``simulate``, ``Result.save``."""
    from . import api

    sc = api.load_scenario(path)
    system = build(sc, path.parent, str(path))  # vehicle file, floor profile: fail before touching the output
    out = output if output is not None else Path("results") / f"{sc.name}.h5"
    check_output_path(out, force)
    if progress_console is not None:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        with Progress(TextColumn(f"[bold]{sc.name}[/]"), BarColumn(), TextColumn("{task.completed}/{task.total} steps"),
                      TimeElapsedColumn(), TimeRemainingColumn(), console=progress_console, transient=True) as prog:
            task = prog.add_task("run", total=sc.n_steps)
            result = api.simulate(sc, system=system, progress=lambda k, n: prog.update(task, completed=k))
    else:
        result = api.simulate(sc, system=system)
    result.save(out, overwrite=True)  # the output path was checked above, before the run
    summary = dict(result.summary)
    summary["_name"] = sc.name
    return summary, out
