"""The ``auvsim`` command: thin Typer commands over the library.

Exit codes: 0 a simulation completed (whatever its verdict), 2 bad input
(scenario, options, output path, a name too long, a damaged results file, a full
disk), 1 an internal error, 3 the command completed and wrote its files but what it
prints could not all be written (a full device, a closed descriptor), 141 the same
because the reader of its output went away (``| head -1``), 128 + the signal when
stopped by SIGINT, SIGTERM or SIGHUP. No traceback unless ``--debug``
(docs/robustness.md, "Exit codes").
"""

from __future__ import annotations

import errno
import signal
import sys
import threading

# A signal that comes before a command defers it (the interpreter's imports, the options) is kept
# for the command (:func:`_guard`), so that Ctrl-C at start-up ends it with 128 + n and one line,
# not a traceback from whatever module was importing. Installed here, before the slow imports,
# when this process is the ``auvsim`` command; else by :func:`main`; never when a program
# imports the module (its signals stay its own).
_EARLY: list[int] = []  # the signals received outside the command's deferral, in order
_DEFERRED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _early(signum, frame):  # noqa: ARG001
    _EARLY.append(signum)


def _defer_start_up() -> None:
    if threading.current_thread() is threading.main_thread():
        for s in _DEFERRED:
            if signal.getsignal(s) is not signal.SIG_IGN:  # ignored at start (nohup): stays ignored
                signal.signal(s, _early)


def _is_the_command() -> bool:
    """True in ``python -m auvsim`` and in the ``auvsim`` console script."""
    main_module = sys.modules.get("__main__")
    spec = getattr(main_module, "__spec__", None)
    if getattr(spec, "name", None) == "auvsim.__main__":
        return True
    return spec is None and bool(sys.argv) and sys.argv[0].rsplit("/", 1)[-1] == "auvsim"


if _is_the_command():
    _defer_start_up()

from pathlib import Path  # noqa: E402 - after the signals are deferred
from typing import Annotated, Literal  # noqa: E402

import typer  # noqa: E402

app = typer.Typer(
    add_completion=True,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="MPC of an underwater vehicle following the sea floor (LTI / LTV internal models, PIQP).",
)


class _Console:
    """A Rich console made on first use: ``auvsim --help`` and completion never make one (Rich's
    console is about a fifth of the command's start-up time; ``--set`` completion imports only
    ``rich.markup``, for its help text)."""

    def __init__(self, **kw):
        self._kw, self._console = kw, None

    @property
    def console(self):
        """The Rich ``Console`` itself (for Rich objects that need one)."""
        if self._console is None:
            from rich.console import Console

            self._console = Console(emoji=False, **self._kw)
        return self._console

    def __getattr__(self, name):
        return getattr(self.console, name)


err = _Console(stderr=True)
out = _Console()


class BadInput(Exception):
    """Bad command-line options; ``problems`` lists each (exit code 2)."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems


def _fail_input(problems: list[str]):
    from ..core.textsafe import markup_safe

    for p in problems:  # messages quote user input: never read them as markup or control sequences
        err.print(f"[bold red]error:[/] {markup_safe(p)}", highlight=False, markup=True, soft_wrap=True)
    raise typer.Exit(2)


def _version(value: bool):
    if value:
        from .. import __version__

        out.print(f"auvsim {__version__}")
        raise typer.Exit(0)


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
):
    pass


def _caused_by_interrupt(exc: BaseException) -> bool:
    """A library that wraps a KeyboardInterrupt (e.g. in a SystemError) is still an interrupt."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _interrupted(what: str):
    """One line and exit 128 + the signal (130 for Ctrl-C, 143 for SIGTERM)."""
    from ..core import interrupt

    name = interrupt.signal_name()
    err.print(f"[bold red]interrupted[/]{'' if name == 'SIGINT' else f' by {name}'}: {what}", soft_wrap=True)
    raise typer.Exit(interrupt.exit_code()) from None


def _name_too_long(exc: OSError) -> str:
    """The message of an ``ENAMETOOLONG`` error: the name, and whether a part of it or the whole path
    is beyond the system's limit (:func:`.report.render.name_too_long`)."""
    import os

    from .report.render import name_too_long

    name = exc.filename if exc.filename is not None else exc.filename2
    if name is None:
        return f"a file name is too long ({exc.strerror})"
    return f"{os.fsdecode(name)}: name too long ({name_too_long(Path(os.fsdecode(name))) or exc.strerror})"


def _guard(fn, debug: bool, interrupted: str = "nothing was written under the output name"):
    """Run ``fn`` mapping domain errors to exit 2 and anything else to exit 1."""
    from ..core import interrupt
    from ..core.guest import PluginError
    from ..results.runfile import OutputError, ResultsError
    from ..scenario import ScenarioError

    try:
        with interrupt.deferred():
            if _EARLY:  # a signal during the start-up: delivered again, now deferred, and the command ends here
                signal.raise_signal(_EARLY[0])
                _EARLY.clear()
                interrupt.check()
            result = fn()
            if interrupt.requested():  # the signal came after the command's last safe point: its work is whole
                _interrupted("the command had completed (its files are written)")
            return result
    except ScenarioError as exc:
        _fail_input(exc.problems)
    except (OutputError, ResultsError) as exc:
        _fail_input([str(exc)])
    except BadInput as exc:
        _fail_input(exc.problems)
    except PluginError as exc:  # a plug-in failed in the loop: one line naming it, the call and the step
        from ..core.textsafe import markup_safe

        err.print(f"[bold red]error:[/] {markup_safe(str(exc))}", highlight=False, markup=True, soft_wrap=True)
        raise typer.Exit(1) from None
    except KeyboardInterrupt:
        _interrupted(interrupted)
    except typer.Exit:
        raise
    except Exception as exc:  # noqa: BLE001 - the one place that turns a bug into exit 1
        if _caused_by_interrupt(exc):
            _interrupted(interrupted)
        if isinstance(exc, OSError) and exc.errno == errno.ENAMETOOLONG:  # a name given (or made from one) is bad input
            _fail_input([_name_too_long(exc)])
        if debug:
            raise
        from ..core.textsafe import markup_safe

        err.print(
            f"[bold red]internal error:[/] {markup_safe(f'{type(exc).__name__}: {exc}')} (run with --debug for a "
            "traceback)",
            highlight=False,
            soft_wrap=True,
        )
        raise typer.Exit(1) from None


ALLOW_LONG_HELP = "Run even when the estimated work is above the bound (see docs/robustness.md)."

ReportFormat = Literal["html", "md"]  # auvsim report --format (its help and completion show the choices)
SchemaKind = Literal["scenario", "vehicle"]  # auvsim schema KIND


def _scalar_members(node: dict, defs: dict) -> list[dict]:
    """The members of a schema node (``$ref``, ``anyOf``/``oneOf`` resolved), flattened."""
    while "$ref" in node:
        node = defs[node["$ref"].rsplit("/", 1)[-1]]
    members = node.get("anyOf") or node.get("oneOf")
    if members:
        return [m for sub in members for m in _scalar_members(sub, defs)]
    return [node]


def set_keys() -> dict[str, tuple[str, list]]:
    """The keys ``sweep --set KEY=...`` can set: every dotted key of the scenario schema
    (:func:`auvsim.app.validate.json_schema`, with the registered controllers, floors, estimators)
    that takes a scalar, mapped to (its description, its fixed values: an enum's, or the registered
    models' names of ``controller.model`` / ``estimator.kind``; [] when free). A key of several
    models with different words takes its block's description. ``sweep:`` and ``tune:`` are not scenario keys."""
    from .validate import json_schema

    schema = json_schema("scenario")
    defs = schema.get("$defs", {})
    keys: dict[str, tuple[str, list]] = {}

    def walk(props: dict, prefix: str, block: str) -> None:
        for name, prop in props.items():
            key = prefix + name
            if key in ("sweep", "tune"):
                continue
            members = _scalar_members(prop, defs)
            scalars = [m for m in members if "properties" not in m and m.get("type") not in ("null", "array", "object")]
            if scalars:
                desc = prop.get("description", "")
                old_desc, values = keys.get(key, (desc, []))
                if old_desc != desc:  # a key of several registered models, each its own words: the block's
                    desc = block
                for m in scalars:
                    values += [v for v in m.get("enum", [m["const"]] if "const" in m else []) if v not in values]
                keys[key] = (desc, values)
            for m in members:
                if "properties" in m:
                    walk(m["properties"], key + ".", prop.get("description", ""))

    walk(schema["properties"], "", "")
    return keys


def _short_help(text: str, width: int = 60) -> str:
    """``text`` on one short line for a completion menu (Typer wraps longer help at the terminal's
    width, and fish would read the wrapped rest as a candidate of its own): cut at a word, the
    closing "default ..." kept."""
    if len(text) <= width:
        return text
    head, sep, tail = text.rpartition("; default ")
    tail = f"; default {tail}" if sep and len(tail) < width // 2 else ""
    cut = text if not tail else head
    cut = cut[: max(width - len(tail) - 3, 10)].rsplit(" ", 1)[0].rstrip(" ,;:(")
    return f"{cut}...{tail}"


def complete_set(incomplete: str) -> list[tuple[str, str]]:
    """Shell completion of ``--set``: the dotted scenario keys as ``KEY=`` (with their
    descriptions), and after ``KEY=`` (or ``KEY=V1,``) the key's fixed values."""
    try:
        keys = set_keys()
    except Exception:  # noqa: BLE001 - completion never fails the shell; no candidates instead
        return []
    from ..core.textsafe import markup_safe  # Typer renders completion help as Rich markup: keep "[s]"

    if "=" in incomplete:
        key, _, vals = incomplete.partition("=")
        desc, values = keys.get(key.strip(), ("", []))
        head, _, last = vals.rpartition(",")
        given = set(head.split(",")) if head else set()
        prefix = f"{key}={head}," if head else f"{key}="
        return [
            (f"{prefix}{v}", markup_safe(_short_help(desc), False))
            for v in map(str, values)
            if v.startswith(last) and v not in given
        ]
    return [
        (f"{k}=", markup_safe(_short_help(desc), False)) for k, (desc, _) in keys.items() if k.startswith(incomplete)
    ]


@app.command()
def run(
    scenarios: Annotated[
        list[str],
        typer.Argument(
            help="Scenario YAML file(s), or shipped scenarios by name "
            "(paper/fig6; auvsim scenarios lists them); each is run in turn.",
            show_default=False,
            metavar="SCENARIO...",
        ),
    ],
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="HDF5 results file [default: results/<scenario name>.h5].")
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help=(
                "KEY=V sets a scenario key by dotted name for this run (the keys of sweep --set, one value); "
                "repeatable; recorded in the results file."
            ),
            metavar="KEY=V",
            autocompletion=complete_set,
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing output file.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    allow_long: Annotated[bool, typer.Option("--allow-long", help=ALLOW_LONG_HELP)] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks of internal errors.")] = False,
):
    """Run closed-loop simulations: HDF5 results and a summary table per scenario."""
    from .runner import run_scenario_file

    def go():
        if output is not None and len(scenarios) > 1:
            raise BadInput(
                [
                    f"--output: one output file for {len(scenarios)} scenarios; give one scenario, "
                    "or leave --output out (each goes to results/<name>.h5)"
                ]
            )
        sets = {}
        if set_:
            from .sweep.spec import parse_run_sets  # the sweep's parser of --set (imported only when given)

            sets = parse_run_sets(set_)
        from ..core.textsafe import markup_safe
        from .builtin import resolve
        from .tables import summary_table

        files = [resolve(s) for s in scenarios]  # a file, or a shipped scenario's name (paper/fig6)
        for scenario in files:
            summary, path = run_scenario_file(
                scenario,
                output,
                force,
                progress_console=None if quiet else err.console,
                allow_long=allow_long,
                sets=sets,
            )
            out.print(summary_table(summary, title=markup_safe(f"{summary['_name']}  ->  {path}")))

    _guard(go, debug)


@app.command()
def sweep(
    scenario: Annotated[
        str,
        typer.Argument(
            help="Base scenario YAML file (may hold a 'sweep:' section), or a shipped scenario by name (paper/fig5).",
            show_default=False,
        ),
    ],
    offsets: Annotated[
        str | None,
        typer.Option("--offsets", help="Initial offsets START:STOP:STEP in m (STOP included when on the grid)."),
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="KEY=V1,V2,... sweeps a scenario key by dotted name; repeatable.",
            metavar="KEY=V1,V2,...",
            autocompletion=complete_set,
        ),
    ] = None,
    seeds: Annotated[
        int | None,
        typer.Option("--seeds", help="Monte Carlo repetitions per case (seeds derived from the scenario seed)."),
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", help="Local worker processes [default: number of cores].")
    ] = None,
    dask: Annotated[
        str | None, typer.Option("--dask", help="Run on an existing Dask cluster, e.g. tcp://HOST:PORT.")
    ] = None,
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="HDF5 file [default: results/<scenario name>-sweep.h5].")
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Complete an interrupted sweep: run only the missing cases.")
    ] = False,
    refine: Annotated[
        bool,
        typer.Option("--refine", help="Bisect each region-of-attraction boundary to --resolution (1 m by default)."),
    ] = False,
    resolution: Annotated[
        list[str] | None,
        typer.Option(
            "--resolution",
            help=(
                "What --refine refines to: R, the offset's resolution in m (default 1); KEY=R for an "
                "initial-state key swept with --set (initial.pitch_rad=0.05) maps the region over the offset "
                "and KEY in two dimensions, refined adaptively. Repeatable, or comma-separated: "
                "--resolution 0.5,initial.pitch_rad=0.05."
            ),
            metavar="R|KEY=R",
        ),
    ] = None,
    refine_regions: Annotated[
        str | None,
        typer.Option(
            "--refine-regions",
            help="Whose boundaries --refine follows: attraction (the default), safe, smooth, comma-separated, or all.",
            metavar="REGIONS",
        ),
    ] = None,
    summary_only: Annotated[
        bool, typer.Option("--summary-only", help="Keep only each case's summary (large sweeps).")
    ] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing output file.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    allow_long: Annotated[bool, typer.Option("--allow-long", help=ALLOW_LONG_HELP)] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks of internal errors.")] = False,
):
    """Sweep initial offsets and scenario keys; map each controller's region of attraction."""

    def go():
        import os

        from .sweep import load_sweep, run_sweep
        from .sweep.executors import DaskExecutor, LocalExecutor, max_workers
        from .tables import roa_tables

        problems = []
        if workers is not None and not 1 <= workers <= max_workers():
            problems.append(
                f"--workers: expected a whole number from 1 to {max_workers()} (4 x the cores, at most "
                f"256), got {workers}"
            )
        if workers is not None and dask is not None:
            problems.append("--workers and --dask: give one or the other")
        if resume and force:
            problems.append("--resume and --force: give one or the other")
        if resolution and not refine:
            problems.append("--resolution: the resolution that --refine refines to; give --refine too")
        if refine_regions is not None and not refine:
            problems.append("--refine-regions: the regions whose boundaries --refine follows; give --refine too")
        if problems:
            raise BadInput(problems)
        from .builtin import resolve
        from .sweep import Resolution, parse_resolution
        from .sweep.roa2d import REGIONS, parse_regions

        path = resolve(scenario)  # a file, or a shipped scenario's name (paper/fig5)
        spec = load_sweep(path, offsets, set_ or [], seeds)
        follow = parse_regions(refine_regions) if refine_regions is not None else REGIONS[:1]
        res = (
            (parse_resolution(resolution, spec, follow=follow) if resolution else Resolution(follow=follow))
            if refine
            else None
        )
        name = spec.base.get("name") if isinstance(spec.base.get("name"), str) else path.stem
        out_path = output if output is not None else Path("results") / f"{name}-sweep.h5"
        executor = DaskExecutor(dask) if dask else LocalExecutor(workers or os.cpu_count() or 1)
        if quiet:
            state = run_sweep(
                spec, out_path, executor, summary_only, resume, force, refine, allow_long=allow_long, resolution=res
            )
        else:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            from .runner import announce_compile

            announce_compile(err.console, spec.controller_models())
            with Progress(
                TextColumn("[bold]sweep[/]"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("cases"),
                TextColumn("[red]{task.fields[failures]} not converged[/]"),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=err.console,
                transient=True,
            ) as prog:
                task = prog.add_task("sweep", total=None, failures=0)
                state = run_sweep(
                    spec,
                    out_path,
                    executor,
                    summary_only,
                    resume,
                    force,
                    refine,
                    progress=lambda d, t, f: prog.update(task, completed=d, total=t, failures=f),
                    allow_long=allow_long,
                    resolution=res,
                )
        from ..core.textsafe import markup_safe

        for table in roa_tables(state, title_suffix=markup_safe(f"  ->  {out_path}"), resolution=res):
            out.print(table)
        for note in state.notes:
            err.print(f"[bold]note:[/] {markup_safe(note)}", highlight=False, markup=True, soft_wrap=True)

    _guard(
        go, debug, interrupted="the finished cases are kept; run the same command with --resume to complete the sweep"
    )


from .tune.command import register as _register_tune  # noqa: E402 - after what it is given

_register_tune(
    app, guard=_guard, bad_input=BadInput, out=out, err=err, complete_set=complete_set, allow_long_help=ALLOW_LONG_HELP
)


@app.command()
def report(
    results: Annotated[
        list[Path],
        typer.Argument(
            help="Run or sweep HDF5 files written by auvsim, or the study file of auvsim tune.", show_default=False
        ),
    ],
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="Report folder [default: <first file>-report next to it].")
    ] = None,
    fmt: Annotated[
        ReportFormat, typer.Option("--format", help="html (one self-contained file) or md (Markdown and PNG files).")
    ] = "html",
    open_: Annotated[bool, typer.Option("--open", help="Open the report in a browser.")] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks of internal errors.")] = False,
):
    """Figures and tables from run and sweep files (the paper's figures, and beyond), or a tune study's front."""

    def go():
        from rich.table import Table

        from ..core.textsafe import markup_safe as escape
        from .report import write_report
        from .tables import REGION_COLUMNS
        from .tune.study import is_study_file

        if len(results) == 1 and is_study_file(results[0]):  # a study of auvsim tune: its front
            from .tune.report import write_study_report

            target, sections = write_study_report(results[0], output, fmt)
        else:
            target, sections = write_report(list(results), output, fmt)
        for s in sections:
            for caption, header, rows in s.tables:
                t = Table(title=escape(f"{s.title}: {caption}"), header_style="bold")
                sets = {i for i, h in enumerate(header) if h in REGION_COLUMNS}
                for i, h in enumerate(header):  # a region's intervals one per line, never wrapped inside
                    t.add_column(escape(h), justify="left" if i == 0 else "right", no_wrap=i in sets)
                for r in rows:
                    t.add_row(*(escape(x.replace(" + ", "\n") if i in sets else x) for i, x in enumerate(r)))
                out.print(t)
            for n in s.notes:
                if n.startswith("PARTIAL"):
                    out.print(f"[bold red]{escape(n)}[/]", soft_wrap=True)
        n_fig = sum(len(s.figures) for s in sections)
        out.print(escape(f"report: {target} ({n_fig} figures)"), soft_wrap=True)
        from ..core import interrupt

        if interrupt.requested():  # the signal came once the report had its name: it is whole, the command ends 128 + n
            _interrupted(f"the report was complete before the signal came: {escape(str(target))}")
        if open_:
            import webbrowser

            webbrowser.open(target.resolve().as_uri())

    _guard(go, debug, interrupted="nothing was written under the report's name")


@app.command()
def schema(
    kind: Annotated[SchemaKind, typer.Argument(help="scenario or vehicle.")] = "scenario",
):
    """Print the JSON Schema of scenario (or vehicle) files, for editors and validators."""
    import json

    from .validate import json_schema

    sys.stdout.write(json.dumps(json_schema(kind), indent=2) + "\n")


@app.command()
def scenarios():
    """List the scenarios that ship with auvsim (auvsim run NAME runs one from any directory)."""
    from .builtin import builtin_scenarios, description

    for name, path in builtin_scenarios().items():
        out.print(f"{name}: {description(path)}", highlight=False, markup=False, soft_wrap=True)


@app.command()
def vehicles():
    """List the vehicle models (vehicle: {model: NAME}) with their states, inputs and sources."""
    from ..core import registry
    from ..vehicle.blame import describe, symbols_refuse_float
    from ..vehicle.composed import Layout, reads_absolute_pitch
    from ..vehicle.models import VEHICLES

    registry.discover()

    def say(text):
        out.print(text, highlight=False, markup=False, soft_wrap=True)

    for m in VEHICLES.values():
        say(f"{m.name}: {m.title}")
        for what, items in (("state", m.states), ("input", m.inputs)):
            for q in items:
                say(f"  {what} {q.name} [{q.unit}]: {q.meaning}")
        unknown = ""
        try:  # the floor angle is a state when the equations read the pitch: found from the default parameters
            with symbols_refuse_float():
                lay = Layout(
                    m,
                    m.rates is not None
                    and (
                        m.floor_angle
                        if m.floor_angle is not None
                        else reads_absolute_pitch(m, m.load("default", None)[0])
                    ),
                )
        except Exception as exc:  # noqa: BLE001 - a plug-in whose default file cannot be read is still listed
            lay = Layout(m)
            probs = getattr(exc, "problems", None)
            why = (
                f"{probs[0]}{f' and {len(probs) - 1} more' if len(probs) > 1 else ''}"
                if probs
                else describe(exc, m, 'its load("default", None) or rates') or f"{type(exc).__name__}: {exc}"
            )
            unknown = (
                f"; whether theta_floor is a state is not known: its default parameters cannot be evaluated ({why})"
            )
        floor = "; theta_floor, the floor angle theta*, which its equations need" if "theta_floor" in lay.names else ""
        held = "".join(f"; {r} held at {'cruise_speed_mps' if r == 'u' else '0'}" for r in lay.constant_roles)
        say(
            f"  state vector: {', '.join(f'{n} [{u}]' for n, u in zip(lay.names, lay.units))} (auvsim's: theta, the "
            f"pitch relative to the floor, eq. 15; kappa, the tracking error, eq. 17; x_f, the sea-floor filter, "
            f"eq. 13{floor}{held}{unknown})"
        )
        defaults = [
            f"cruise_speed_mps {m.cruise_speed_mps:g}" if m.cruise_speed_mps is not None else "",
            f"controller.beta_max_rad {m.input_bound:.6g}" if m.input_bound is not None else "",
        ]
        if any(defaults):
            say(f"  defaults: {', '.join(d for d in defaults if d)}")
        for src in m.sources:
            say(f"  source: {src}")


@app.command()
def validate(
    files: Annotated[list[Path], typer.Argument(help="Scenario or vehicle YAML files.", show_default=False)],
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks of internal errors.")] = False,
):
    """Check scenario and vehicle files without running them: every problem listed (exit 2), else exit 0."""

    def go():
        from .validate import validate_file

        problems = []
        for f in files:
            found, kind = validate_file(f)
            problems.extend(found)
            if not found:
                out.print(f"{f}: valid {kind} file", highlight=False, markup=False, soft_wrap=True)
        if problems:
            raise BadInput(problems)

    _guard(go, debug)


cache_app = typer.Typer(
    no_args_is_help=True,
    help="Show or empty auvsim's caches (compiled kernels, generated "
    "vehicle modules), which live in the user's cache directory (AUVSIM_CACHE_DIR sets it).",
)
app.add_typer(cache_app, name="cache")


@cache_app.command("info")
def cache_info():
    """Where each cache lives, its size and file count."""
    from .cache import info_lines

    for line in info_lines():
        out.print(line, highlight=False, markup=False, soft_wrap=True)


@cache_app.command("clear")
def cache_clear():
    """Remove the compiled kernels and generated modules of the user cache (the next run compiles again).
    Exit 2 when a file could not be removed (each named), as for a full disk."""
    from .cache import clear

    said, problems = clear()
    for line in said or ["nothing to clear"]:
        out.print(line, highlight=False, markup=False, soft_wrap=True)
    for p in problems:
        err.print(f"error: {p}", highlight=False, markup=False, soft_wrap=True)
    if problems:
        raise typer.Exit(2)


def main():  # console-script entry point
    """The ``auvsim`` console script: the command, then its exit code (the module's notes), also when
    what it prints could not be written (:mod:`.stdio`) or a signal came outside its deferral (one
    that defers none, as ``auvsim scenarios``, or after its work)."""
    from . import stdio

    _defer_start_up()
    stdio.guard()
    try:
        app(prog_name="auvsim")
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    if code == 0 and _EARLY:
        name = signal.Signals(_EARLY[0]).name
        err.print(
            f"[bold red]interrupted[/]{'' if name == 'SIGINT' else f' by {name}'}: the command had completed",
            soft_wrap=True,
        )
        code = 128 + _EARLY[0]
    code, say = stdio.finish(code)
    if say:
        from ..core.textsafe import markup_safe

        err.print(f"[bold red]error:[/] {markup_safe(say)}", highlight=False, soft_wrap=True)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
