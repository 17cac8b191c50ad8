"""``auvsim report``: figures and tables from run and sweep files, as HTML or Markdown.

matplotlib (Agg backend) is imported only here. Every figure is built in
memory first; the files are written at the end, each under a temporary name
and renamed, so that a failed report leaves nothing half-written.
"""

from __future__ import annotations

import base64
import html
import io
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .metrics import FIELDS, format_value
from .results import ResultsError, open_results, read_summary

VERDICT_COLOURS = {"converged": "#2ca02c", "not converged": "#ff7f0e", "diverged": "#d62728",
                   "collision": "#9467bd", "stalled": "#8c564b", "error": "#000000"}
PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
           "#bcbd22", "#17becf"]
FIGSIZE = (8.0, 7.5)
DPI = 110


@dataclass
class RunData:
    label: str
    path: str
    attrs: dict
    summary: dict
    d: dict  # dataset name -> array
    ref_alt: float


@dataclass
class Figure:
    name: str
    title: str
    caption: str
    png: bytes


@dataclass
class Section:
    title: str
    notes: list[str] = field(default_factory=list)
    tables: list[tuple[str, list[str], list[list[str]]]] = field(default_factory=list)  # caption, header, rows
    figures: list[Figure] = field(default_factory=list)


RUN_DATASETS = ("time_s", "plant/state", "plant/altitude_m", "plant/position_m", "seafloor/height_m",
                "estimate/state", "estimate/covariance_diag", "control/beta_rad", "control/input_weight",
                "solver/status", "solver/solve_time_s", "step_time_s")


RUN_WIDTH = {"plant/state": 6, "plant/position_m": 2, "estimate/state": 6, "estimate/covariance_diag": 6}


def _read_run_group(g, path: str) -> dict:
    import h5py

    missing = [n for n in RUN_DATASETS if not isinstance(g.get(n), h5py.Dataset)]
    if missing:
        raise ResultsError(f"{path}: run data incomplete (missing {', '.join(missing)}); the file may be truncated")
    d = {n: np.asarray(g[n][()]) for n in RUN_DATASETS}
    n = d["time_s"].shape[0] if d["time_s"].ndim == 1 else -1
    for name, a in d.items():
        want = (n, RUN_WIDTH[name]) if name in RUN_WIDTH else (n,)
        if n < 1 or a.shape != want or a.dtype.kind not in "fiu":
            raise ResultsError(f"{path}: dataset {name} has shape {a.shape} ({a.dtype}), expected {want} numbers")
    return d


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "axes.grid": True, "grid.alpha": 0.3, "legend.fontsize": 8,
                         "axes.titlesize": 10, "figure.dpi": DPI})
    return plt


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return buf.getvalue()


# -- run figures ---------------------------------------------------------------------------------
def fig_three_panel(runs: list[RunData], colours: dict[str, str], name: str, title: str) -> Figure:
    """The paper's figure: rudder, tracking error, trajectory in the vertical plane."""
    plt = _plt()
    fig, ax = plt.subplots(3, 1, figsize=FIGSIZE, constrained_layout=True)
    for r in runs:
        c = colours[r.label]
        t = r.d["time_s"]
        ax[0].step(t, r.d["control/beta_rad"], where="post", color=c, lw=0.9, label=r.label)
        ax[1].plot(t, r.d["plant/state"][:, 4], color=c, lw=1.2, label=r.label)
        x, z = r.d["plant/position_m"][:, 0], r.d["plant/position_m"][:, 1]
        floor = r.d["seafloor/height_m"]
        ax[2].plot(x, z, color=c, lw=1.4, label=f"{r.label}: vehicle")
        ax[2].plot(x, floor + r.ref_alt, color=c, lw=0.8, ls="--", alpha=0.8, label=f"{r.label}: reference")
        ax[2].fill_between(x, floor, np.nanmin(floor) - 5.0, color=c, alpha=0.10, lw=0)
        ax[2].plot(x, floor, color=c, lw=0.8, alpha=0.6)
    bmax = max(_beta_max(r) for r in runs)
    for s in (-1, 1):
        ax[0].axhline(s * bmax, color="k", lw=0.6, ls=":")
    ax[0].set(ylabel="rudder beta [rad]", xlabel="time [s]", title="controlled input")
    ax[1].axhline(0.0, color="k", lw=0.6)
    ax[1].set(ylabel="tracking error kappa [m]", xlabel="time [s]", title="tracking error (altitude - reference)")
    ax[2].set(xlabel="distance along track x [m]", ylabel="height z [m]",
              title="vertical plane: vehicle (solid), reference (dashed), sea floor (shaded)")
    ax[0].legend(loc="upper right", ncol=min(3, len(runs)))
    cap = ("Rudder angle (bounds dotted), tracking error, and the trajectory in the vertical plane with the "
           "sea floor and the reference line, as in the paper's figs. 2-7.")
    return Figure(name, title, cap, _png(fig))


def _beta_max(r: RunData) -> float:
    import yaml

    try:
        from . import yamlsafe

        return float(yamlsafe.load(r.attrs["scenario_yaml"])["controller"].get("beta_max_rad", 0.5))
    except (KeyError, TypeError, AttributeError, ValueError, yaml.YAMLError):
        return 0.5


def fig_pitch(runs: list[RunData], colours) -> Figure:
    plt = _plt()
    fig, ax = plt.subplots(1, 1, figsize=(8.0, 3.0), constrained_layout=True)
    for r in runs:
        ax.plot(r.d["time_s"], r.d["plant/state"][:, 3], color=colours[r.label], lw=1.1, label=r.label)
    for s in (-1, 1):
        ax.axhline(s * math.pi / 2, color="k", lw=0.7, ls=":")
    ax.set(xlabel="time [s]", ylabel="pitch theta [rad]",
           title="pitch relative to the sea floor (dotted: |theta| = pi/2, heading backward beyond)")
    ax.legend(loc="lower right", ncol=min(3, len(runs)))
    return Figure("pitch", "Pitch", "Pitch relative to the floor; beyond the dotted lines the vehicle heads backward.",
                  _png(fig))


def fig_estimation(r: RunData, colour: str, name: str) -> Figure:
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(8.0, 4.6), constrained_layout=True, sharex=True)
    t = r.d["time_s"]
    est, tru, cov = r.d["estimate/state"], r.d["plant/state"], r.d["estimate/covariance_diag"]
    for a, i, lab, unit in ((ax[0], 4, "altitude (kappa)", "m"), (ax[1], 3, "pitch (theta)", "rad")):
        e = est[:, i] - tru[:, i]
        s2 = 2.0 * np.sqrt(np.maximum(cov[:, i], 0.0))
        a.fill_between(t, -s2, s2, color=colour, alpha=0.2, lw=0, label="EKF 2-sigma")
        a.plot(t, e, color=colour, lw=0.9, label="estimate - truth")
        a.axhline(0.0, color="k", lw=0.5)
        a.set(ylabel=f"error [{unit}]", title=f"estimation error, {lab}")
        finite = e[np.isfinite(e)]
        if finite.size:
            lim = max(np.percentile(np.abs(finite), 99.5) * 1.5, np.nanmedian(s2) * 2 if np.isfinite(s2).any() else 0, 1e-6)
            a.set_ylim(-lim, lim)
    ax[1].set_xlabel("time [s]")
    ax[0].legend(loc="upper right", ncol=2)
    return Figure(name, f"Estimation error: {r.label}",
                  "Estimate minus truth with the EKF's 2-sigma band (zero band: the true state was used).", _png(fig))


# -- sweep figures --------------------------------------------------------------------------------
def _cfg_label(cfg: dict) -> str:
    return ", ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in cfg.items()) or "base"


def sweep_figures(state, f, stem: str, facts: dict) -> list[Figure]:
    from .sweep import OFFSET_KEY, config_of, configurations, offset_of, roa_table_rows

    spec = state.spec
    plt = _plt()
    figs = []
    keys = [k for k in spec.axes if k != OFFSET_KEY]
    configs = configurations(spec)
    labels = [_cfg_label(dict(zip(keys, c))) for c in configs]
    colours = {c: PALETTE[i % len(PALETTE)] for i, c in enumerate(configs)}
    rows_by_cfg = {c: [r for r in state.rows.values() if config_of(spec, r.case) == c] for c in configs}
    has_off = OFFSET_KEY in spec.axes
    if has_off:
        fig, ax = plt.subplots(figsize=(8.0, 1.0 + 0.55 * len(configs)), constrained_layout=True)
        seen = set()
        for yi, c in enumerate(configs):
            for r in rows_by_cfg[c]:
                v = r.verdict
                jitter = 0.12 * (r.case.rep - (spec.seeds - 1) / 2) / max(1, spec.seeds)
                ax.scatter([offset_of(spec, r.case)], [yi + jitter], c=VERDICT_COLOURS.get(v, "#000"),
                           marker="D" if r.case.refined else "o", s=22 if r.case.refined else 34,
                           edgecolors="none", label=None if v in seen else v, zorder=3)
                seen.add(v)
        for yi, entry in enumerate(roa_table_rows(state)):
            ref = entry.get("roa_refined")
            if ref is not None:
                for edge in ref[:2]:
                    ax.plot([edge, edge], [yi - 0.35, yi + 0.35], color="k", lw=1.5, zorder=4)
        ax.set_yticks(range(len(configs)), labels)
        ax.set_ylim(-0.6, len(configs) - 0.4)
        ax.set(xlabel="initial offset [m] (positive = above the reference)", title="region of attraction")
        ax.scatter([], [], marker="D", c="grey", s=22, label="refined case")
        ax.plot([], [], color="k", lw=1.5, label="region boundary")
        fig.legend(loc="outside lower center", ncol=5, fontsize=8)
        figs.append(Figure(f"{stem}_roa", "Region of attraction",
                           "Each case coloured by verdict (diamonds: cases added by --refine); black bars: the edges "
                           "of the converged interval around the smallest |offset|.", _png(fig)))

        fig, ax = plt.subplots(2, 1, figsize=(8.0, 6.0), constrained_layout=True, sharex=True)
        for c, lab in zip(configs, labels):
            pts = sorted(((offset_of(spec, r.case), r.summary or {}, r.verdict) for r in rows_by_cfg[c]),
                         key=lambda t: t[0])
            conv = [(o, s) for o, s, v in pts if v == "converged"]
            if conv:
                ax[0].plot([o for o, _ in conv], [s["settling_time_s"] for _, s in conv], "o-", ms=3, lw=1,
                           color=colours[c], label=lab)
                ax[1].plot([o for o, _ in conv], [s["tv_beta_rad"] for _, s in conv], "o-", ms=3, lw=1,
                           color=colours[c], label=lab)
        ax[0].set(ylabel="settling time [s]", title="settling time of converged cases")
        ax[1].set(ylabel="total variation of beta [rad]", xlabel="initial offset [m]",
                  title="input oscillation (total variation of beta) of converged cases")
        if ax[0].get_legend_handles_labels()[0]:
            ax[0].legend(loc="upper left", ncol=2)
        else:
            ax[0].text(0.5, 0.5, "no converged case", transform=ax[0].transAxes, ha="center")
        figs.append(Figure(f"{stem}_settling_tv", "Settling time and input oscillation",
                           "Per configuration, over the initial offset; converged cases only.", _png(fig)))

        if spec.seeds > 1:
            fig, ax = plt.subplots(figsize=(8.0, 3.2), constrained_layout=True)
            for entry, c, lab in zip(roa_table_rows(state), configs, labels):
                p = entry["probability"]
                ax.plot(list(p), list(p.values()), "o-", ms=3, color=colours[c], label=lab)
            ax.set(xlabel="initial offset [m]", ylabel="P(converged)", ylim=(-0.05, 1.05),
                   title=f"convergence probability ({spec.seeds} seeds per offset)")
            ax.legend(loc="lower left", ncol=2)
            figs.append(Figure(f"{stem}_probability", "Convergence probability",
                               "Share of the Monte Carlo repetitions that converged, per offset.", _png(fig)))

    # solve-time distribution: per-step times where stored, else per-case medians
    fig, ax = plt.subplots(figsize=(8.0, 3.2), constrained_layout=True)
    per_step = False
    data = []
    for c in configs:
        vals = []
        for r in rows_by_cfg[c]:
            g = f["cases_data"].get(r.case.key)
            if g is None:
                continue
            if "solver/solve_time_s" in g:
                per_step = True
                st = g["solver/solve_time_s"][()]
                vals.append(st[np.isfinite(st) & (st > 0)] * 1e6)
            elif "summary" in g and "solve_time_median_ms" in g["summary"].attrs:
                vals.append(np.array([float(g["summary"].attrs["solve_time_median_ms"]) * 1e3]))
        data.append(np.concatenate(vals) if vals else np.array([]))
    if any(d.size for d in data):
        ax.boxplot([d if d.size else [np.nan] for d in data], orientation="horizontal", showfliers=False, tick_labels=labels)
        allv = np.concatenate([d for d in data if d.size])
        lo, hi = np.percentile(allv, [1, 99])
        if lo > 0 and hi / lo > 20:  # several orders of magnitude (e.g. NMPC next to QPs): log axis
            ax.set_xscale("log")
    ax.set(xlabel="solver time per step [us]" if per_step else "median solver time per case [us]",
           title="solve-time distribution" + ("" if per_step else " (summary-only file: per-case medians)"))
    figs.append(Figure(f"{stem}_solve_time", "Solve-time distribution",
                       "Box: quartiles, whiskers: 1.5 IQR, outliers not drawn; wall time of the solver call alone "
                       "(PIQP's solve(), or IPOPT for NMPC).",
                       _png(fig)))
    return figs


# -- tables ---------------------------------------------------------------------------------------
def run_table(runs: list[RunData]) -> tuple[str, list[str], list[list[str]]]:
    keys = list(FIELDS)
    header = ["figure"] + [r.label for r in runs]
    rows = []
    for k in keys:
        label = FIELDS[k][0].strip()
        vals = [format_value(k, r.summary[k]) if k in r.summary else "-" for r in runs]
        rows.append([label] + vals)
    return "Summary", header, rows


def sweep_tables(state) -> list[tuple[str, list[str], list[list[str]]]]:
    from .tables import ROA_CAPTION, roa_cells

    header, rows, p_header, p_rows = roa_cells(state)
    out = [("Region of attraction per configuration", header, rows)]
    if p_rows:
        out.append(("Convergence probability per initial offset (m)", p_header, p_rows))
    return out


# -- assembling ------------------------------------------------------------------------------------
def _stem(path: Path, used: set) -> str:
    s = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in path.stem)
    base, i = s, 2
    while s in used:
        s, i = f"{base}_{i}", i + 1
    used.add(s)
    return s


def build_report(paths: list[Path], console=None) -> list[Section]:
    """Read every file (all checked before any figure is drawn) and build the sections."""
    runs: list[RunData] = []
    sweeps = []
    files = []
    try:
        for p in paths:
            f = open_results(p, probe=True)
            files.append(f)
            try:
                _read_file(p, f, runs, sweeps)
            except ResultsError:
                raise
            except (OSError, RuntimeError, KeyError, ValueError, TypeError, AttributeError, IndexError) as exc:
                raise ResultsError(f"{p}: damaged or not a valid auvsim results file "
                                   f"({type(exc).__name__}: {exc})") from None
        try:
            return _sections(runs, sweeps)
        except (OSError, RuntimeError, KeyError, ValueError, TypeError, AttributeError, IndexError) as exc:
            names = ", ".join(str(p) for p in paths)
            raise ResultsError(f"{names}: a results file holds data that cannot be drawn "
                               f"({type(exc).__name__}: {exc})") from None
    finally:
        for f in files:
            f.close()


def _read_file(p: Path, f, runs: list, sweeps: list) -> None:
    """Read one open results file into ``runs`` or ``sweeps`` (raises on anything malformed)."""
    import h5py

    from .sweep import load_sweep_state

    kind = f.attrs.get("kind")
    if isinstance(kind, bytes):
        kind = kind.decode("utf-8", "replace")
    if kind == "run":
        attrs = {k: f.attrs[k] for k in f.attrs}
        base_label = label = str(attrs.get("scenario_name", p.stem))
        n = 2
        while any(r.label == label for r in runs):
            label = f"{base_label} ({p.name})" if n == 2 else f"{base_label} ({p.name}, {n - 1})"
            n += 1
        if not isinstance(f.get("summary"), h5py.Group):
            raise ResultsError(f"{p}: run file without a summary; the file may be truncated")
        summary = read_summary(f)
        d = _read_run_group(f, str(p))
        alt = d["plant/altitude_m"] - d["plant/state"][:, 4]
        ref = float(np.nanmedian(alt)) if np.isfinite(alt).any() else 0.0
        runs.append(RunData(label, str(p), attrs, summary, d, ref))
    elif kind == "sweep":
        if not isinstance(f.get("cases_data"), h5py.Group) or not isinstance(f.get("cases"), h5py.Dataset):
            raise ResultsError(f"{p}: sweep file without its cases; the file may be truncated")
        state, facts = load_sweep_state(f, str(p))
        sweeps.append((p, f, state, facts))
    else:
        raise ResultsError(f"{p}: unknown kind {kind!r} (expected 'run' or 'sweep')")


def _sections(runs: list[RunData], sweeps: list) -> list[Section]:
    from .tables import ROA_CAPTION

    sections = []
    if runs:
        colours = {r.label: PALETTE[i % len(PALETTE)] for i, r in enumerate(runs)}
        sec = Section("Runs" if len(runs) > 1 else f"Run: {runs[0].label}")
        for r in runs:
            sec.notes.append(f"{r.label}: {r.path}, auvsim {r.attrs.get('auvsim_version')}, seed {r.attrs.get('seed')}, "
                             f"created {r.attrs.get('created')}; verdict {r.summary.get('verdict')} "
                             f"({r.summary.get('end_detail', '')})")
        sec.tables.append(run_table(runs))
        used: set = set()
        stems = [_stem(Path(r.path), used) for r in runs]
        if len(runs) > 1:
            sec.figures.append(fig_three_panel(runs, colours, "runs_overlay", "All runs, overlaid"))
        for r, stem in zip(runs, stems):
            sec.figures.append(fig_three_panel([r], colours, f"{stem}_three_panel", f"Run {r.label}"))
        sec.figures.append(fig_pitch(runs, colours))
        for r, stem in zip(runs, stems):
            sec.figures.append(fig_estimation(r, colours[r.label], f"{stem}_estimation"))
        sections.append(sec)
    used_s: set = set()
    for p, f, state, facts in sweeps:
        sec = Section(f"Sweep: {f.attrs.get('scenario_name', p.stem)}")
        axes = ", ".join(f"{k} ({len(v)} values)" for k, v in state.spec.axes.items())
        sec.notes.append(f"{p}: axes {axes}; {state.spec.seeds} seed(s) per case; auvsim {f.attrs.get('auvsim_version')}, "
                         f"created {f.attrs.get('created')}")
        if not facts["complete"]:
            sec.notes.append(f"PARTIAL sweep: {facts['grid_done']} of {facts['grid_cases']} grid cases finished "
                             f"(and {facts['refined_cases']} refined cases); run the same sweep with --resume to complete it. "
                             "Everything below describes the finished cases only.")
        sec.tables.extend(sweep_tables(state))
        sec.notes.append(f"Table: {ROA_CAPTION}.")
        sec.figures.extend(sweep_figures(state, f, _stem(p, used_s), facts))
        sections.append(sec)
    return sections


def _html_table(caption, header, rows) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in header)
    b = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><caption>{html.escape(caption)}</caption><thead><tr>{h}</tr></thead><tbody>{b}</tbody></table>"


CSS = """body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:980px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:1em 0;font-size:.88em}caption{text-align:left;font-weight:600;padding:.3em 0}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}th:first-child,td:first-child{text-align:left}
th{background:#f3f3f3}figure{margin:1.5em 0}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.88em;color:#444}.note{font-size:.9em;color:#333}.partial{color:#a40000;font-weight:600}"""


def render_html(sections: list[Section], title: str) -> str:
    from . import __version__

    parts = [f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
             f"<style>{CSS}</style></head><body><h1>{html.escape(title)}</h1>"
             f"<p class='note'>Generated by auvsim {__version__}. Self-contained: figures are embedded.</p>"]
    for s in sections:
        parts.append(f"<h2>{html.escape(s.title)}</h2>")
        for n in s.notes:
            cls = "partial" if n.startswith("PARTIAL") else "note"
            parts.append(f"<p class='{cls}'>{html.escape(n)}</p>")
        for t in s.tables:
            parts.append(_html_table(*t))
        for fg in s.figures:
            b64 = base64.b64encode(fg.png).decode()
            parts.append(f"<figure id='{fg.name}'><img alt='{html.escape(fg.title)}' src='data:image/png;base64,{b64}'>"
                         f"<figcaption><b>{html.escape(fg.title)}.</b> {html.escape(fg.caption)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)


def _md_table(caption, header, rows) -> str:
    esc = [[c.replace("|", "\\|") for c in r] for r in [header] + rows]
    lines = [f"**{caption.replace('|', chr(92) + '|')}**", "", "| " + " | ".join(esc[0]) + " |",
             "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in esc[1:]]
    return "\n".join(lines)


def render_md(sections: list[Section], title: str) -> str:
    from . import __version__

    out = [f"# {title}", "", f"Generated by auvsim {__version__}.", ""]
    for s in sections:
        out += [f"## {s.title}", ""]
        out += [f"{n}\n" for n in s.notes]
        for t in s.tables:
            out += [_md_table(*t), ""]
        for fg in s.figures:
            out += [f"![{fg.title}]({fg.name}.png)", "", f"*{fg.title}.* {fg.caption}", ""]
    return "\n".join(out)


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_report(paths: list[Path], out_dir: Path | None, fmt: str) -> tuple[Path, list[Section]]:
    from .results import OutputError

    if fmt not in ("html", "md"):
        raise OutputError(f"--format: expected html or md, got {fmt!r}")
    sections = build_report(paths)
    out_dir = out_dir if out_dir is not None else paths[0].parent / f"{paths[0].stem}-report"
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a directory")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out_dir}: cannot create directory ({exc.strerror or exc})") from None
    title = "auvsim report: " + ", ".join(p.name for p in paths)
    try:
        if fmt == "html":
            target = out_dir / "report.html"
            _write_atomic(target, render_html(sections, title).encode())
        else:
            for s in sections:
                for fg in s.figures:
                    _write_atomic(out_dir / f"{fg.name}.png", fg.png)
            target = out_dir / "report.md"
            _write_atomic(target, render_md(sections, title).encode())
    except OSError as exc:
        raise OutputError(f"{out_dir}: cannot write the report ({exc.strerror or exc})") from None
    return target, sections
