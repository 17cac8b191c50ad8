"""The sweep driver: a study (:class:`.study.Study`) run to its file: validate its cases, run them
through an executor, write the file as they finish (:mod:`.store`), refine round after round; and
the state of a sweep read back from its file."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ...core import interrupt
from ...core.errors import ScenarioError
from ...results.metrics import is_converged
from ...results.outlock import output_lock
from .resolution import Resolution, refined_cap_note
from .spec import Case, SweepSpec, case_data, parse_scalar, validate_cases
from .store import ROW_FIGURES, Row, SweepFile, SweepState, check_journal, make_row, row_dtype
from .study import Study, spec_from_file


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
    study = Study(spec, resolution or Resolution(), refine)  # the spec, parsed once, and its refinement
    try:
        state = _run_checked(study, output, executor, summary_only, resume, force, progress, allow_long, option_names)
    finally:  # one worker pool (or Dask client) served the grid and every refine round, or the checks refused
        close = getattr(executor, "close", None)
        if close is not None:
            close()
    interrupt.check()  # a signal while the file was closed: it is complete, and the command ends 128 + n
    return state


def _run_checked(study: Study, output, executor, summary_only, resume, force, progress, allow_long, option_names):
    """:func:`run_sweep` once its pool is starting: the checks, then the sweep under its locks."""
    from ...results.runfile import OutputError, check_output_path, journal_path
    from ..runner import input_paths
    from ..workbound import check_work

    spec = study.spec
    first = study.first()
    prepare = getattr(executor, "prepare", None)
    if prepare is not None:  # local workers: they import and warm while the cases are checked
        from .warm import vehicle_of

        with vehicle_of(case_data(spec, first), spec.base_dir):  # warmed with the sweep's own vehicle
            prepare()
    # the base with the first value of every axis before the grid is made: a base that is invalid
    # by itself is refused at once, whatever the number of cases
    validate_cases(spec, [first])
    cases = study.grid()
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
        return _run_locked(study, output, executor, summary_only, resume, progress, cases, inputs)


def _run_locked(study: Study, output, executor, summary_only, resume, progress, cases, inputs) -> SweepState:
    """The sweep once its output is locked (see :func:`run_sweep`)."""
    spec = study.spec
    check_journal(output)
    dtype = row_dtype(spec, {k: list(v) for k, v in spec.axes.items()})
    attrs = study.file_attrs(cases, summary_only)
    sf = SweepFile(output, spec, summary_only, attrs, dtype, inputs)
    state = SweepState(spec)
    by_key = {c.key: c for c in cases}
    failed: list[OSError] = []  # the write error that stopped the sweep (a full disk)
    try:
        done = _open(sf, resume, output)
    except OSError as exc:
        sf.abort()
        raise _write_failed(output, exc, 0, len(cases)) from None
    except BaseException:
        sf.release()
        raise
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

            payloads = [study.payload(c, summary_only) for c in batch]
            if payloads:
                executor.run(payloads, on_result)

        if study.refine:  # what --refine refines to, from the start: a partial sweep's report maps it too
            sf.set_attr("refine_resolution_json", study.resolution.to_json())
        if progress is not None:
            progress(counter["done"], counter["total"], counter["failures"])
        handle(todo)
        while study.refine:  # each round from the cases that ran (so --resume goes on where it stopped)
            batch = study.next_round(state.rows)
            if not batch:
                break
            note = refined_cap_note(sum(r.case.refined for r in state.rows.values()) + len(batch))
            if note is not None:
                state.notes.append(note)
                break
            validate_cases(spec, batch)
            counter["total"] += len(batch)
            handle(batch)
        sf.set_attr("regions_json", json.dumps(study.regions(state)))  # the regions, for readers of the file
        if study.refine:  # the cases it took, against a full grid at the resolution; a plane's maps
            sf.set_attr("n_cases", len(state.rows))
            sf.set_attr("n_grid_equivalent_cases", study.grid_equivalent())
            if study.resolution.plane:
                sf.set_attr("region_maps_json", json.dumps([m.record() for m in study.maps(state.rows)]))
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
            except BaseException:  # a Ctrl-C in the last write: nothing left open (--resume repairs it)
                sf.release()
                raise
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

    from ...results.runfile import ResultsError

    try:
        spec = spec_from_file(f, source)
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
