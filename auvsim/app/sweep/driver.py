"""The sweep driver: validate, run the cases through an executor, write the file, refine;
and the state of a sweep read back from its file."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ...core import interrupt
from ...core.errors import ScenarioError
from ...results.metrics import is_converged
from ...results.outlock import output_lock
from .roa import refinement_round, regions_record
from .roa2d import Resolution, grid_equivalent, maps_record, plane_refinement_round, refined_cap_note, region_maps
from .spec import Case, SweepSpec, case_data, expand, make_case, parse_scalar, validate_cases
from .store import ROW_FIGURES, Row, SweepFile, SweepState, check_journal, make_row, row_dtype


def run_sweep(
    spec: SweepSpec,
    output: Path,
    executor,
    summary_only: bool,
    resume: bool,
    force: bool,
    refine: bool,
    progress=None,
    allow_long: bool = False,
    option_names: tuple[str, str] = ("--resume", "--force"),
    resolution: Resolution | None = None,
) -> SweepState:
    """Run the sweep and write ``output``. ``progress(done, total, failures)`` if given;
    ``resolution``: what ``refine`` refines to (:class:`.roa2d.Resolution`: the offset's resolution,
    default :data:`.roa.REFINE_TOL_M`, and the second axis of a two-dimensional region);
    ``allow_long``: run above the work bound (:mod:`auvsim.app.workbound`). One writer per output:
    the output's lock and its journal's (:mod:`auvsim.results.outlock`) are held from before the first
    case to the end."""
    try:
        state = _run_checked(
            spec, output, executor, summary_only, resume, force, refine, progress, allow_long, option_names, resolution
        )
    finally:  # one worker pool (or Dask client) served the grid and every refine round, or the checks refused
        close = getattr(executor, "close", None)
        if close is not None:
            close()
    interrupt.check()  # a signal while the file was closed: it is complete, and the command ends 128 + n
    return state


def _run_checked(
    spec, output, executor, summary_only, resume, force, refine, progress, allow_long, option_names, resolution
):
    """:func:`run_sweep` once its pool is starting: the checks, then the sweep under its locks."""
    from ...results.runfile import OutputError, check_output_path, journal_path
    from ..runner import input_paths
    from ..workbound import check_work

    first = make_case(spec, tuple(v[0] for v in spec.axes.values()), 0)
    prepare = getattr(executor, "prepare", None)
    if prepare is not None:  # local workers: they import and warm while the cases are checked
        from .warm import vehicle_of

        with vehicle_of(case_data(spec, first), spec.base_dir):  # warmed with the sweep's own vehicle
            prepare()
    # the base with the first value of every axis before the grid is made: a base that is invalid
    # by itself is refused at once, whatever the number of cases
    validate_cases(spec, [first])
    cases = expand(spec)
    work, costliest, inputs = validate_cases(spec, cases)
    if costliest is not None:
        check_work(costliest, spec.source, allow_long, len(cases), work)
    check_output_path(output, True, inputs=input_paths(costliest, spec.base_dir, spec.source) if costliest else ())
    interrupt.check()  # a signal while the cases were checked: nothing is written
    # the journal's name too: no other auvsim writer may take OUT.journal as its output meanwhile
    with output_lock(output), output_lock(journal_path(output)):
        if output.exists() and not (resume or force):
            resume_name, force_name = option_names
            raise OutputError(
                f"{output}: already exists; use {resume_name} to complete it or {force_name} to start again"
            )
        return _run_locked(
            spec, output, executor, summary_only, resume, refine, progress, cases, inputs, resolution or Resolution()
        )


def _run_locked(
    spec, output, executor, summary_only, resume, refine, progress, cases, inputs, resolution: Resolution
) -> SweepState:
    """The sweep once its output is locked (see :func:`run_sweep`)."""
    from ... import __version__
    from ...results.runfile import SCHEMA_VERSION

    check_journal(output)
    all_values = {k: list(v) for k, v in spec.axes.items()}
    dtype = row_dtype(spec, all_values)
    import datetime as _dt

    import piqp

    from ...core.numerics import platform as numerics_platform

    attrs = {
        "auvsim_version": __version__,
        "schema_version": SCHEMA_VERSION,
        "scenario_yaml": spec.text,
        "scenario_name": str(spec.base.get("name", "")),
        "sweep_spec": spec.to_json(),
        "seed": int(spec.base.get("seed", 0)) if isinstance(spec.base.get("seed", 0), int) else 0,
        "seeds": json.dumps(sorted({c.seed for c in cases})),
        "n_grid_cases": len(cases),
        "summary_only": summary_only,
        "refine": refine,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "piqp_version": piqp.__version__,
        "numerics_platform": numerics_platform(),
    }
    sf = SweepFile(output, spec, summary_only, attrs, dtype, inputs)
    state = SweepState(spec)
    by_key = {c.key: c for c in cases}
    failed: list[OSError] = []  # the write error that stopped the sweep (a full disk)
    try:
        done = _open(sf, resume, output)
    except OSError as exc:
        sf.abort()
        raise _write_failed(output, exc, 0, len(cases)) from None
    if sf.rebuilt_note:
        state.notes.append(sf.rebuilt_note)
    if done is not None:
        for r in sf.rows_from_file():
            c = by_key.get(r["key"]) or case_from_row(spec, r)
            state.rows[c.key] = Row(
                c, r["verdict"], {f: r.get(f, math.nan) for f in ROW_FIGURES}, r["error"], r["wall_time_s"]
            )
        todo = [c for c in cases if c.key not in done]
    else:
        todo = cases

    failures = sum(1 for r in state.rows.values() if not is_converged(r.verdict))
    total = len(cases) + sum(1 for r in state.rows.values() if r.case.refined)
    counter = {"done": len(state.rows), "total": total, "failures": failures}
    complete = False
    try:

        def handle(batch: list[Case]):
            keyed = {c.key: c for c in batch}

            def on_result(result):
                c = keyed[result["key"]]
                row = make_row(dtype, spec, c, result)
                try:
                    sf.add(row, result)
                except OSError as exc:
                    failed.append(exc)
                    raise
                s = result["summary"]
                verdict = s["verdict"] if s else "error"
                state.rows[c.key] = Row(c, verdict, s, result["error"], result["wall_time_s"])
                counter["done"] += 1
                counter["failures"] += not is_converged(verdict)
                if progress is not None:
                    progress(counter["done"], counter["total"], counter["failures"])

            payloads = [
                {
                    "key": c.key,
                    "data": case_data(spec, c),
                    "source": spec.source,
                    "base_dir": str(spec.base_dir),
                    "summary_only": summary_only,
                }
                for c in batch
            ]
            if payloads:
                executor.run(payloads, on_result)

        if refine:  # what --refine refines to, from the start: a partial sweep's report maps it too
            sf.set_attr("refine_resolution_json", resolution.to_json())
        if progress is not None:
            progress(counter["done"], counter["total"], counter["failures"])
        handle(todo)
        while refine:  # each round from the cases that ran (so --resume goes on where it stopped)
            batch = (
                plane_refinement_round(spec, state.rows, resolution)
                if resolution.plane
                else refinement_round(spec, state.rows, resolution.offset, resolution.follow)
            )
            if not batch:
                break
            note = refined_cap_note(sum(r.case.refined for r in state.rows.values()) + len(batch))
            if note is not None:
                state.notes.append(note)
                break
            validate_cases(spec, batch)
            counter["total"] += len(batch)
            handle(batch)
        sf.set_attr("regions_json", json.dumps(regions_record(state)))  # the regions, for readers of the file
        if refine:  # the cases it took, against a full grid at the resolution; a plane's maps
            sf.set_attr("n_cases", len(state.rows))
            sf.set_attr("n_grid_equivalent_cases", grid_equivalent(spec, resolution))
            if resolution.plane:
                sf.set_attr("region_maps_json", json.dumps(maps_record(region_maps(spec, state.rows, resolution))))
        complete = True
    except OSError:
        if not failed:
            raise
    finally:
        if not failed:
            try:
                sf.close(complete)
            except OSError as exc:
                failed.append(exc)
        if failed:
            sf.abort()
    if failed:
        raise _write_failed(output, failed[0], len(state.rows), counter["total"]) from None
    return state


def _open(sf: SweepFile, resume: bool, output: Path) -> set[str] | None:
    """Create the output, or open it (or rebuild it from its journal) for ``--resume``; returns the
    keys of the cases it already holds (``None`` for a new sweep)."""
    done = None
    if resume and output.exists():
        done = sf.resume()
    elif resume:  # the output was removed after a full disk: its journal is all there is
        done = sf.resume_from_journal()
    if done is None:
        sf.create()
    return done


def _write_failed(output: Path, exc: OSError, done: int, total: int):
    """The one-line error of a sweep stopped by a failed write (a full disk)."""
    from ...results.runfile import OutputError

    journal = output.with_name(output.name + ".journal")
    kept = (
        (
            f"the {done} finished cases are kept in {journal}; when there is space, the same command with "
            "--resume completes the sweep"
        )
        if done
        else "no case had finished"
    )
    return OutputError(
        f"{output}: cannot write ({exc.strerror or exc}) after {done} of {total} cases; the output was removed; {kept}"
    )


def case_from_row(spec: SweepSpec, r: dict) -> Case:
    """The case of a table row read back as a dict (text axis values parsed again as scalars)."""
    vals = []
    for k in spec.axes:
        v = r[k]
        if isinstance(v, str):
            try:
                v = parse_scalar(v)
            except ScenarioError as exc:
                why = "; ".join(p.split(": ", 1)[-1] for p in exc.problems)
                raise ScenarioError([f"column {k!r} of row {r.get('key')!r}: {why}"]) from None
        vals.append(v)
    return Case(r["key"], tuple(vals), int(r["rep"]), int(r["seed"]), bool(r["refined"]))


def load_sweep_state(f, source: str) -> tuple[SweepState, dict]:
    """Rebuild the sweep's spec and rows from an open sweep file; also return facts about it."""
    import yaml

    from ...core import yamlsafe
    from ...results.runfile import ResultsError

    try:
        meta = json.loads(f.attrs["sweep_spec"])
        text = f.attrs["scenario_yaml"]
        base = yamlsafe.load(text) or {}
        base = dict(base) if isinstance(base, dict) else {}
        base.pop("sweep", None)
        spec = SweepSpec(
            source, text, base, Path(source).parent, {k: list(v) for k, v in meta["axes"].items()}, int(meta["seeds"])
        )
        table = f["cases"][:]
    except (KeyError, ValueError, TypeError, OSError, yaml.YAMLError) as exc:
        raise ResultsError(f"{source}: a sweep file with missing or damaged parts ({exc})") from None
    state = SweepState(spec)
    names = table.dtype.names
    # column by column (text decoded), then one dict per row: fast for 100,000s of rows
    cols = [
        [v.decode() if isinstance(v, bytes) else v for v in table[n].tolist()]
        if table.dtype[n].kind == "S"
        else table[n].tolist()
        for n in names
    ]
    for rec in zip(*cols):
        r = dict(zip(names, rec))
        if not r["key"]:  # a row whose write was cut short by a kill (--resume removes it)
            continue
        try:
            c = case_from_row(spec, r)
        except ScenarioError as exc:  # a damaged axis value in the table (it is text parsed again)
            raise ResultsError(
                f"{source}: a sweep file with missing or damaged parts (cases table: {'; '.join(exc.problems)})"
            ) from None
        state.rows[c.key] = Row(
            c, r["verdict"], {k: r.get(k, math.nan) for k in ROW_FIGURES}, r["error"], r["wall_time_s"]
        )
    grid = int(f.attrs.get("n_grid_cases", 0))
    grid_done = sum(1 for r in state.rows.values() if not r.case.refined)
    facts = {
        "complete": bool(f.attrs.get("complete", False)),
        "grid_cases": grid,
        "grid_done": grid_done,
        "refined_cases": len(state.rows) - grid_done,
    }
    return state, facts
