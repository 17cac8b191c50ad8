"""One scenario to one result: build, simulate, summarise (shared by run and sweep), and write."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..results.outlock import output_lock
from ..results.runfile import check_output_path
from ..scenario import Scenario, load_with_origin
from ..scenario import origin as _origin

# the simulator (the loop, the compiled kernels it loads) is imported where a scenario is built: a
# command that refuses its input before then does not pay for it (about 0.4 s)


def simulate_scenario(sc, base_dir: Path, source: str, progress=None, system=None):
    """Run a validated scenario (on ``system`` if it is built already); return the trajectory,
    its summary and the system."""
    from ..loop.simulate import simulate as simulate_loop
    from ..loop.system import build
    from ..results.metrics import MetricSpec, summarise_trajectory

    system = build(sc, base_dir, source) if system is None else system
    spec = MetricSpec.from_scenario(sc)
    smooth = _smooth_judge(spec) if sc.simulation.stop_when_decided else None
    tr = simulate_loop(system, progress=progress, smooth=smooth)
    return tr, summarise_trajectory(tr, spec), system


def _smooth_judge(spec):
    """For a run that stops once decided (:class:`auvsim.loop.simulate.Decided`): whether the input
    of the run up to row ``k`` is smooth as its verdict would judge it there, by the verdict's own
    measure (:func:`auvsim.results.metrics.oscillation_figures` over the last 20 s, given the
    samples of that window and two before it: the window's figure is the same as over the whole)."""
    import numpy as np

    from ..results.metrics import OSCILLATION_WINDOW_S, oscillation_figures

    back = int(np.ceil(OSCILLATION_WINDOW_S / spec.dt_s)) + 2

    def smooth(tr, k: int) -> bool:
        lo = max(0, k + 1 - back)
        beta = np.asarray(tr.beta_rad[: k + 1], dtype=float)[lo:]
        time_s = np.asarray(tr.time_s[: k + 1], dtype=float)[lo:]
        figs = oscillation_figures(time_s, beta, spec.beta_max_rad, spec.dt_s, k * spec.dt_s)
        return figs["oscillation_steady_rad"] <= spec.oscillation_max_rad

    return smooth


def named_inputs(sc, base_dir: Path) -> list[tuple[str, str, Path]]:
    """``(role, name as the scenario gives it, path)`` of the vehicle file and the sea-floor
    profile CSV a scenario reads (none for the built-in defaults)."""
    out = []
    for role, name in (
        ("vehicle", sc.vehicle_ref.file if sc.vehicle_ref.file != "default" else None),
        ("seafloor profile", getattr(sc.seafloor, "csv", None)),
    ):
        if isinstance(name, str):
            p = Path(name)
            out.append((role, name, p if p.is_absolute() else Path(base_dir) / p))
    return out


def input_paths(sc, base_dir: Path, source) -> list[Path]:
    """The files a scenario reads: itself, its vehicle file and its sea-floor profile CSV."""
    return [Path(source)] + [p for _, _, p in named_inputs(sc, base_dir)]


@dataclass
class Result:
    """One simulated run: the scenario, its trajectory (:class:`auvsim.loop.simulate.Trajectory`,
    time-major arrays of ``n`` rows), the summary figures (dict, SI units; keys as in the
    results file's ``summary`` group) and the provenance (the results file's attributes)."""

    scenario: Scenario
    trajectory: object
    summary: dict
    provenance: dict

    def save(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write the results file ``auvsim run`` writes (atomically); refuses an existing file
        unless ``overwrite``. Returns the path."""
        from ..results.runfile import check_output_path, write_run_file

        path = Path(path)
        check_output_path(path, overwrite, force_name="overwrite=True")
        sc = self.scenario
        write_run_file(
            path,
            self.trajectory,
            dict(self.summary),
            self.provenance,
            sc.reference.altitude_m,
            sc.controller.beta_max_rad,
        )
        return path

    def to_xarray(self):
        """The run as an ``xarray.Dataset``, as :func:`open_run` reads it from the saved file."""
        import tempfile

        from ..results.readers import open_run

        with tempfile.TemporaryDirectory() as d:
            ds = open_run(self.save(Path(d) / "run.h5"))
            return ds.load()


def simulate(sc: Scenario | str | Path, progress=None, system=None) -> Result:
    """Run the closed loop of ``sc`` (a :class:`Scenario`, or the path of a scenario file, as
    :func:`auvsim.load_scenario` reads it) in this process. ``progress(k, n)`` is called every 100
    steps; ``system`` (advanced): the loop already built by :func:`auvsim.loop.system.build`."""
    from ..results.runfile import provenance

    if isinstance(sc, (str, Path)):
        from ..scenario import load_with_origin

        sc = load_with_origin(Path(sc))

    _data, text, base_dir, source = _origin(sc)
    tr, summary, system = simulate_scenario(sc, base_dir, source, progress=progress, system=system)
    attrs = provenance(text, sc, system.vehicle_text, system.nu_trim, system.vehicle)
    return Result(sc, tr, summary, attrs)


def with_sets(sc: Scenario, sets: dict) -> Scenario:
    """``sc`` with the dotted keys of ``sets`` (``auvsim run --set``) set and validated again; the
    scenario keeps its file's text (the run file records ``sets`` beside it: ``scenario_set_json``).
    A problem is a ``ScenarioError`` naming the file, the key and what it expects, and the ``--set``
    items it came from."""
    from ..scenario import ScenarioError, variant, with_origin

    if not sets:
        return sc
    _data, text, base_dir, source = _origin(sc)
    given = ", ".join(f"{k}={v}" for k, v in sets.items())
    try:
        out = variant(sc, sets)
    except ScenarioError as exc:
        raise ScenarioError([f"{p} (--set {given})" for p in exc.problems]) from None
    return with_origin(out, _origin(out)[0], text, base_dir, source)


def run_scenario_file(
    path: Path,
    output: Path | None,
    force: bool,
    progress_console=None,
    allow_long: bool = False,
    sets: dict | None = None,
):
    """Return the summary (with ``_name``) and the output path. Raises domain errors on bad input
    (also work above the bound of :mod:`auvsim.app.workbound` unless ``allow_long``). ``sets``:
    dotted scenario keys to set for this run (``--set``: :func:`with_sets`), recorded in the run
    file (``scenario_set_json``). The library API underneath (:mod:`auvsim.api`): ``load_scenario``,
    :func:`simulate`, :meth:`Result.save`; one writer per output (:mod:`auvsim.results.outlock`)."""
    import json

    from .workbound import check_work

    sc = with_sets(load_with_origin(path), sets or {})
    check_work(sc, str(path), allow_long)
    from ..loop.system import build

    system = build(sc, path.parent, str(path))  # vehicle file, floor profile: fail before touching the output
    out = output if output is not None else Path("results") / f"{sc.name}.h5"
    inputs = input_paths(sc, path.parent, path)
    check_output_path(out, force, inputs=inputs)
    with output_lock(out):
        check_output_path(out, force, inputs=inputs)  # another writer may have finished meanwhile
        result = _simulate(sc, system, progress_console)
        if sets:
            result.provenance["scenario_set_json"] = json.dumps(sets, sort_keys=True)
        result.save(out, overwrite=True)  # the output path was checked above, under the lock
    summary = dict(result.summary)
    summary["_name"] = sc.name
    summary["_n_states"] = system.dyn_model.nx  # the NEES band of the summary table
    return summary, out


COMPILE_NOTE = "compiling the kernels for this machine (once after an install or an update, about a minute)"


def compile_note(models) -> str:
    """:data:`COMPILE_NOTE` if a run of these controller models will compile its kernels first
    (numba's disk cache holds no version of them for this machine), else ``""``."""
    from ..core.jit import cache_is_warm
    from ..mpc import CONTROLLERS
    from ..world.plant import plant_step

    kernels = [plant_step]
    for m in dict.fromkeys(models):  # the kernels each controller model declares
        kernels.extend(CONTROLLERS[m].kernels() if m in CONTROLLERS else ())
    return COMPILE_NOTE if any(cache_is_warm(k) is False for k in kernels) else ""


def announce_compile(console, models) -> None:
    """Print :func:`compile_note` of ``models`` on ``console`` (a Rich console), if any."""
    note = compile_note(models)
    if note:
        console.print(f"[dim]{note}[/]", highlight=False, soft_wrap=True)


def _simulate(sc, system, progress_console):
    if progress_console is None:
        return simulate(sc, system=system)
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from ..core.textsafe import markup_safe

    announce_compile(progress_console, [sc.controller.model])
    with Progress(
        TextColumn(f"[bold]{markup_safe(sc.name, False)}[/]"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} steps"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=progress_console,
        transient=True,
    ) as prog:
        task = prog.add_task("run", total=sc.n_steps)
        return simulate(sc, system=system, progress=lambda k, n: prog.update(task, completed=k))
