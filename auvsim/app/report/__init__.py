"""``auvsim report``: figures and tables from run and sweep files, as HTML or Markdown.

matplotlib (Agg backend) is imported only in :mod:`.figures`. Every file is read and
checked first (:mod:`.read`), every figure is built in memory, and the files are written
at the end, into a temporary folder that then takes the report's name (:func:`.render.write_folder`),
so that a failed or interrupted report leaves nothing half-written. A signal (deferred by the
command, :mod:`auvsim.core.interrupt`) ends the report before the next file is read, the next
figure is drawn or rendered, or the next file is written.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from ...results.metrics import FIELDS, format_value
from ...results.metrics import label as field_label
from ...results.runfile import READ_ERRORS, ResultsError, open_results, probe_hdf5
from .figures import (
    DPI,
    FIGSIZE,
    PALETTE,
    VERDICT_COLOURS,
    Figure,
    fig_estimation,
    fig_pitch,
    fig_three_panel,
    fig_transient,
)
from .read import RUN_DATASETS, RUN_WIDTH, RunData, read_file, read_run_group
from .render import CSS, Section, render_html, render_md, write_atomic
from .size import size_figure
from .sweep_figures import fig_region_map, sweep_figures


def _n_states(runs: list[RunData]) -> int | None:
    """The state count of the runs (their NEES band), None when they differ or are unknown."""
    counts = {r.d["plant/state"].shape[1] for r in runs if getattr(r.d.get("plant/state"), "ndim", 0) == 2}
    return counts.pop() if len(counts) == 1 else None


def run_table(runs: list[RunData]) -> tuple[str, list[str], list[list[str]]]:
    """The summary figures of the runs side by side: (caption, header, rows)."""
    keys = list(FIELDS)
    header = ["figure"] + [r.label for r in runs]
    rows = []
    for k in keys:
        label = field_label(k, _n_states(runs)).strip()
        vals = [format_value(k, r.summary[k]) if k in r.summary else "-" for r in runs]
        rows.append([label] + vals)
    return "Summary", header, rows


def _difference(key: str, v, v0) -> str:
    """``v - v0`` of one summary figure as text with its unit and sign; text figures: same / differs."""
    import math

    fmt = FIELDS[key][2]
    if fmt == "s" or isinstance(v, str) or isinstance(v0, str):
        return "same" if v == v0 else "differs"
    if v is None or v0 is None or not (math.isfinite(v) and math.isfinite(v0)):
        return "-" if v is None or v0 is None or (math.isnan(v) and math.isnan(v0)) else "n/a"
    d = v - v0
    mag = int(abs(d)) if fmt == "d" else float(abs(d))
    return ("+" if d >= 0 else "-") + format_value(key, mag)


def comparison_table(runs: list[RunData]) -> tuple[str, list[str], list[list[str]]]:
    """Run versus run: the summary figures of the runs side by side, each with its difference to the
    first run: (caption, header, rows)."""
    first = runs[0]
    header = ["figure", first.label]
    for r in runs[1:]:
        header += [r.label, f"difference to {first.label}"]
    rows = []
    for k in FIELDS:
        if k == "verdict_rule":
            continue
        row = [
            field_label(k, _n_states(runs)).strip(),
            format_value(k, first.summary[k]) if k in first.summary else "-",
        ]
        for r in runs[1:]:
            have = k in r.summary and k in first.summary
            row += [
                format_value(k, r.summary[k]) if k in r.summary else "-",
                _difference(k, r.summary[k], first.summary[k]) if have else "-",
            ]
        rows.append(row)
    return f"Run versus run: differences to {first.label}", header, rows


def probability_columns(state, p_header: list[str]) -> int:
    """The offsets (columns) of the convergence-probability table of ``state`` with header ``p_header``."""
    from ..tables import config_keys

    return len(p_header) - max(1, len(config_keys(state.spec)))


def sweep_tables(state, roa_rows: list[dict] | None = None) -> list[tuple[str, list[str], list[list[str]]]]:
    """The region-of-attraction table of a sweep, and its convergence probabilities where there are seeds
    (and at most :data:`~.bounds.MAX_PROBABILITY_COLUMNS` offsets). ``roa_rows``: the
    :func:`auvsim.app.sweep.roa_table_rows` of ``state`` when already computed."""
    from ..tables import roa_cells
    from .bounds import MAX_PROBABILITY_COLUMNS

    header, rows, p_header, p_rows = roa_cells(state, roa_rows)
    out = [("Region of attraction per configuration", header, rows)]
    if p_rows and probability_columns(state, p_header) <= MAX_PROBABILITY_COLUMNS:
        out.append(("Convergence probability per initial offset (m)", p_header, p_rows))
    return out


# -- assembling ------------------------------------------------------------------------------------
MAX_STEM = 100  # bytes of a file's name in its figures' names: NAME_three_panel.png fits any file system


def _stem(path: Path, used: set) -> str:
    s = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in path.stem)
    while len(os.fsencode(s)) > MAX_STEM:
        s = s[:-1]
    base, i = s, 2
    while s in used:
        s, i = f"{base}_{i}", i + 1
    used.add(s)
    return s


def build_report(paths: list[Path]) -> list[Section]:
    """Read every file (all checked before any figure is drawn) and build the sections."""
    runs: list[RunData] = []
    sweeps = []
    files = []
    from ...core import interrupt

    try:
        for p in paths:
            interrupt.check()
            try:
                mode = probe_hdf5(p) if p.is_file() else "full"  # open_results reports a missing file
            except ResultsError:
                interrupt.check()  # the probe child ended by the signal (Ctrl-C reaches its group): the signal
                raise
            interrupt.check()
            f = open_results(p, deep_links=mode == "full")
            files.append(f)
            try:
                read_file(p, f, runs, sweeps, mode)
            except ResultsError:
                raise
            except READ_ERRORS as exc:
                raise ResultsError(
                    f"{p}: damaged or not a valid auvsim results file ({type(exc).__name__}: {exc})"
                ) from None
        interrupt.check()
        try:
            return _sections(runs, sweeps)
        except READ_ERRORS as exc:
            names = ", ".join(str(p) for p in paths)
            raise ResultsError(
                f"{names}: a results file holds data that cannot be drawn ({type(exc).__name__}: {exc})"
            ) from None
    finally:
        for f in files:
            f.close()


def _sections(runs: list[RunData], sweeps: list) -> list[Section]:
    from ..sweep import OFFSET_KEY, roa_table_rows
    from ..tables import ROA_CAPTION
    from .bounds import MAX_PROBABILITY_COLUMNS

    sections = []
    if runs:
        colours = {r.label: PALETTE[i % len(PALETTE)] for i, r in enumerate(runs)}
        sec = Section("Runs" if len(runs) > 1 else f"Run: {runs[0].label}")
        for r in runs:
            sec.notes.append(
                f"{r.label}: {r.path}, auvsim {r.attrs.get('auvsim_version')}, seed {r.attrs.get('seed')}, "
                f"created {r.attrs.get('created')}; verdict {r.summary.get('verdict')} "
                f"({r.summary.get('end_detail', '')})"
            )
        sec.tables.append(run_table(runs))
        if len(runs) > 1:
            sec.tables.append(comparison_table(runs))
        used: set = set()
        stems = [_stem(Path(r.path), used) for r in runs]
        if len(runs) > 1:
            sec.figures.append(fig_three_panel(runs, colours, "runs_overlay", "All runs, overlaid"))
        for r, stem in zip(runs, stems):
            sec.figures.append(fig_three_panel([r], colours, f"{stem}_three_panel", f"Run {r.label}"))
        sec.figures.append(fig_transient(runs, colours))
        sec.figures.append(fig_pitch(runs, colours))
        for r, stem in zip(runs, stems):
            sec.figures.append(fig_estimation(r, colours[r.label], f"{stem}_estimation"))
        sections.append(sec)
    used_s: set = set()
    for p, f, state, facts in sweeps:
        sec = Section(f"Sweep: {f.attrs.get('scenario_name', p.stem)}")
        axes = ", ".join(f"{k} ({len(v)} values)" for k, v in state.spec.axes.items())
        sec.notes.append(
            f"{p}: axes {axes}; {state.spec.seeds} seed(s) per case; auvsim {f.attrs.get('auvsim_version')}, "
            f"created {f.attrs.get('created')}"
        )
        if not facts["complete"]:
            sec.notes.append(
                f"PARTIAL sweep: {facts['grid_done']} of {facts['grid_cases']} grid cases finished "
                f"(and {facts['refined_cases']} refined cases); run the same sweep with --resume to complete it. "
                "Everything below describes the finished cases only."
            )
        roa_rows = roa_table_rows(state)  # once, for the tables and the figures
        tables = sweep_tables(state, roa_rows)
        sec.tables.extend(tables)
        sec.notes.append(f"Table: {ROA_CAPTION}.")
        if state.spec.seeds > 1 and len(tables) == 1 and len(state.spec.axes.get(OFFSET_KEY, [])) > 1:
            sec.notes.append(
                f"The convergence probability is not tabulated: more than {MAX_PROBABILITY_COLUMNS} "
                "offsets (the figure shows it)."
            )
        stem = _stem(p, used_s)
        sec.figures.extend(sweep_figures(state, f, stem, facts, roa_rows))
        sec.figures.extend(fg for fg in [size_figure(state, stem)] if fg is not None)
        _refinement_parts(sec, p, f, state, stem)
        sections.append(sec)
    return sections


def _refinement_parts(sec: Section, p: Path, f, state, stem: str) -> None:
    """A refined sweep's parts of its section: what the refinement took and, for a region over two
    axes, the regions' areas per configuration and their map."""
    from ..sweep import region_maps
    from ..sweep.roa2d import stored_resolution
    from ..tables import map_cells, refinement_cells

    try:
        res = stored_resolution(f.attrs.get("refine_resolution_json"), state.spec)
    except ValueError as exc:
        raise ResultsError(f"{p}: {exc}; the file is damaged") from None
    if res is None:
        return
    if res.plane:
        maps = region_maps(state.spec, state.rows, res)
        caption, header, rows = map_cells(state, res, maps)
        sec.tables.append((f"Regions over the offset and {res.key} per configuration", header, rows))
        sec.notes.append(f"Regions table: {caption}.")
        if maps:
            sec.figures.append(fig_region_map(maps, res, stem))
    caption, header, rows = refinement_cells(state, res)
    sec.tables.append(("Refinement", header, rows))
    sec.notes.append(f"Refinement table: {caption}.")


def write_report(paths: list[Path], out_dir: Path | None, fmt: str) -> tuple[Path, list[Section]]:
    """Build the report of ``paths`` and write it (``fmt`` html or md) into ``out_dir``; return its path.
    Every name is checked before anything is read; the report is written all or nothing
    (:func:`.render.write_folder`), and a signal ends it (``KeyboardInterrupt``) at the next figure
    or file, with nothing under its name."""
    from ...results.runfile import OutputError
    from .render import name_too_long, staging_name

    if fmt not in ("html", "md"):
        raise OutputError(f"--format: expected html or md, got {fmt!r}")
    for p in paths:
        why = name_too_long(p)
        if why:
            raise ResultsError(f"{p}: name too long ({why})")
    made_from = None if out_dir is not None else paths[0]
    out_dir = out_dir if out_dir is not None else paths[0].parent / f"{paths[0].stem}-report"
    extra = len(os.fsencode(staging_name(out_dir).name)) - len(os.fsencode(out_dir.name))
    why = name_too_long(out_dir, extra)
    if why:
        hint = f"; the report folder is named after {made_from.name}: give another with -o" if made_from else ""
        raise OutputError(f"{out_dir}: name too long ({why}){hint}")
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a directory")
    above = out_dir.parent
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir():  # a regular file where a folder must be made: said before anything is drawn
        raise OutputError(f"{out_dir}: cannot create directory ({os.strerror(errno.ENOTDIR)}: {above})")
    sections = build_report(paths)
    return write_sections(out_dir, sections, "auvsim report: " + ", ".join(p.name for p in paths), fmt), sections


def write_sections(out_dir: Path, sections, title: str, fmt: str) -> Path:
    """Write a report's ``sections`` into ``out_dir`` all or nothing: ``report.html``, or
    ``report.md`` with its figures as PNG files; returns the report's path. ``OutputError`` when
    the folder cannot be made or written (a full disk: nothing of this report is left)."""
    from ...results.runfile import OutputError
    from .render import FolderError, write_folder

    # text read from the files may hold bytes that are not UTF-8 (h5py gives them as lone
    # surrogates): in the report they are visible escapes (\udc80), never an internal error
    if fmt == "html":
        target = out_dir / "report.html"
        files = {target.name: lambda: render_html(sections, title).encode("utf-8", "backslashreplace")}
    else:
        target = out_dir / "report.md"
        files = {f"{fg.name}.png": (lambda fg=fg: fg.png) for s in sections for fg in s.figures}
        files[target.name] = lambda: render_md(sections, title).encode("utf-8", "backslashreplace")
    try:
        write_folder(out_dir, files)
    except FolderError as exc:
        raise OutputError(f"{exc.filename}: cannot create directory ({exc.strerror or exc})") from None
    except OSError as exc:  # write_folder removed what it had written
        raise OutputError(f"{out_dir}: cannot write the report ({exc.strerror or exc})") from None
    return target


__all__ = [
    "CSS",
    "DPI",
    "FIGSIZE",
    "PALETTE",
    "RUN_DATASETS",
    "RUN_WIDTH",
    "VERDICT_COLOURS",
    "Figure",
    "RunData",
    "Section",
    "build_report",
    "comparison_table",
    "fig_estimation",
    "fig_pitch",
    "fig_region_map",
    "fig_three_panel",
    "fig_transient",
    "read_file",
    "read_run_group",
    "render_html",
    "render_md",
    "run_table",
    "sweep_figures",
    "sweep_tables",
    "write_atomic",
    "write_report",
]
