"""A study read back: its trials, the non-dominated ones (optuna's Pareto front), the front as a
figure and a table (``auvsim report study.db``, html or md like every report), and the scenario
with one trial's values (``auvsim tune ... --export N``)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from ...core.errors import ResultsError, ScenarioError
from .spec import OBJECTIVES, PAPER_WEIGHTS


@dataclass
class TrialRow:
    number: int
    state: str  # COMPLETE, FAIL, RUNNING
    params: dict
    values: dict  # objective -> value (all four when the trial finished)
    role: str  # "scenario", "paper" or ""
    reason: str  # why it failed
    front: bool
    at_top: bool = False  # its region reaches the top of the offset grid: the true edge may lie above


@dataclass
class Front:
    path: Path
    objectives: list[str]
    params: list[str]
    own_offset_m: float
    source: str
    trials: list[TrialRow]

    def finished(self) -> list[TrialRow]:
        return [t for t in self.trials if t.state == "COMPLETE"]


def load_front(path: Path) -> Front:
    """The trials of the study file ``path`` and which are non-dominated."""
    from .study import SPEC_ATTR, load_study

    study = load_study(path)
    try:
        rec = json.loads(study.user_attrs[SPEC_ATTR])
        ident = rec["identity"]
        objectives = list(ident["objectives"])
        params = [p["key"] for p in ident["params"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise ResultsError(f"{path}: a study with a damaged auvsim tune record ({exc})") from None
    all_trials = study.get_trials(deepcopy=False)
    done = [t for t in all_trials if t.state.name == "COMPLETE"]
    front = {t.number for t in study.best_trials} if done else set()
    rows = []
    for t in all_trials:
        try:
            vals = json.loads(t.user_attrs.get("all_values", "{}"))
        except ValueError:
            vals = {}
        if t.values:
            vals.update(dict(zip(objectives, t.values)))
        rows.append(
            TrialRow(
                t.number,
                t.state.name,
                dict(t.params),
                vals,
                str(t.user_attrs.get("role", "")),
                str(t.user_attrs.get("fail_reason", "")),
                t.number in front,
                bool(t.user_attrs.get("region_at_grid_top", False)),
            )
        )
    return Front(path, objectives, params, float(rec.get("own_offset_m", math.nan)), str(rec.get("source", "")), rows)


def _short(key: str) -> str:
    return key.rsplit(".", 1)[-1]


def _v(x) -> str:
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def _role(f: Front, t: TrialRow) -> str:
    if t.role == "scenario":
        paper = all(
            math.isclose(float(t.params.get(k, math.nan)), v) for k, v in PAPER_WEIGHTS.items() if k in t.params
        ) and any(k in t.params for k in PAPER_WEIGHTS)
        return "scenario's own (paper's)" if paper else "scenario's own"
    return "paper's weights" if t.role == "paper" else ""


def front_table(f: Front) -> tuple[str, list[str], list[list[str]]]:
    """The non-dominated trials: number, the objectives (with direction and unit), the parameters."""
    header = (
        ["trial"]
        + [f"{o} [{OBJECTIVES[o][1]}] ({'max' if OBJECTIVES[o][0] == 'maximize' else 'min'})" for o in f.objectives]
        + [_short(k) for k in f.params]
        + ["note"]
    )
    rows = []
    for t in sorted(
        (t for t in f.trials if t.front),
        key=lambda t: [(-1 if OBJECTIVES[o][0] == "maximize" else 1) * t.values.get(o, math.nan) for o in f.objectives],
    ):
        rows.append(
            [str(t.number)]
            + [_v(t.values.get(o, math.nan)) for o in f.objectives]
            + [_v(t.params.get(k, "")) for k in f.params]
            + [
                "; ".join(
                    x
                    for x in (
                        _role(f, t),
                        "region at the grid's top: at least" if t.at_top and "region" in f.objectives else "",
                    )
                    if x
                )
            ]
        )
    n_done = len(f.finished())
    caption = (
        f"Pareto front: {len(rows)} non-dominated of {n_done} finished trials"
        f" ({sum(t.state == 'FAIL' for t in f.trials)} failed)"
    )
    return caption, header, rows


def failed_table(f: Front) -> tuple[str, list[str], list[list[str]]] | None:
    bad = [t for t in f.trials if t.state == "FAIL"]
    if not bad:
        return None
    return (
        "Failed trials",
        ["trial"] + [_short(k) for k in f.params] + ["reason"],
        [[str(t.number)] + [_v(t.params.get(k, "")) for k in f.params] + [t.reason] for t in bad],
    )


def fig_front(f: Front):
    """Region size against settling time, coloured by oscillation; the front joined, the scenario's
    own weights and the paper's marked."""
    from ..report.figures import Figure, _plt, _png

    plt = _plt()
    done = [t for t in f.finished() if all(k in t.values for k in ("region", "settling", "oscillation"))]
    fig, ax = plt.subplots(figsize=(7.5, 5.0), layout="constrained")
    if done:
        x = [t.values["region"] for t in done]
        y = [t.values["settling"] for t in done]
        c = [t.values["oscillation"] for t in done]
        sc = ax.scatter(x, y, c=c, cmap="viridis", vmin=0.0, vmax=max(max(c), 1e-3), s=28, zorder=2)
        fig.colorbar(sc, ax=ax, label="input oscillation at the scenario's offset [rad]")
        fr = sorted((t for t in done if t.front), key=lambda t: t.values["region"])
        if fr:
            ax.plot(
                [t.values["region"] for t in fr],
                [t.values["settling"] for t in fr],
                color="0.3",
                lw=0.8,
                zorder=1,
                label="non-dominated trials",
            )
            ax.scatter(
                [t.values["region"] for t in fr],
                [t.values["settling"] for t in fr],
                facecolors="none",
                edgecolors="k",
                s=70,
                zorder=3,
            )
        for t in done:
            label = _role(f, t)
            if label:
                ax.scatter(
                    [t.values["region"]],
                    [t.values["settling"]],
                    marker="*" if t.role == "scenario" else "D",
                    s=180,
                    facecolors="none",
                    edgecolors="red" if t.role == "scenario" else "magenta",
                    linewidths=1.5,
                    zorder=4,
                    label=f"trial {t.number}: {label}",
                )
        ax.legend(loc="best")
    else:
        ax.text(0.5, 0.5, "no finished trial", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("region of attraction over the offset: its upper edge (or measure) [m] (max)")
    ax.set_ylabel(f"settling time at the offset {f.own_offset_m:g} m [s] (min)")
    objectives = ", ".join(f"{o} ({OBJECTIVES[o][0]})" for o in f.objectives)
    return Figure(
        "pareto_front",
        "Pareto front of the study",
        f"{len(done)} finished trials of {f.path.name}; objectives {objectives}; the front is optuna's "
        "non-dominated set over the study's objectives (circled)",
        _png(fig),
    )


def study_sections(path: Path):
    from ..report.render import Section

    f = load_front(path)
    sec = Section(f"Tune study {path.name}")
    sec.notes.append(
        f"Scenario {f.source}; parameters {', '.join(f.params)}; objectives "
        + "; ".join(f"{o}: {OBJECTIVES[o][2]} ({OBJECTIVES[o][0]})" for o in f.objectives)
        + "."
    )
    running = [t.number for t in f.trials if t.state == "RUNNING"]
    if running:
        sec.notes.append(
            f"PARTIAL: trials {', '.join(map(str, running))} were left running by an interrupted tune; "
            "the same tune command with --resume completes them."
        )
    sec.tables.append(front_table(f))
    ft = failed_table(f)
    if ft:
        sec.tables.append(ft)
    sec.figures.append(fig_front(f))
    return [sec]


def write_study_report(path: Path, out_dir: Path | None, fmt: str):
    """The report of a study: the front figure and the tables, html or md, written all or nothing."""
    from ...results.runfile import OutputError
    from ..report import write_sections

    if fmt not in ("html", "md"):
        raise OutputError(f"--format: expected html or md, got {fmt!r}")
    out_dir = out_dir if out_dir is not None else path.parent / f"{path.stem}-report"
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a directory")
    sections = study_sections(path)
    return write_sections(out_dir, sections, f"auvsim report: {path.name}", fmt), sections


def export_trial(spec, path: Path, number: int) -> str:
    """The scenario of ``spec`` with trial ``number``'s values of the study ``path``, as YAML."""
    from .spec import exported_scenario

    f = load_front(path)
    by_number = {t.number: t for t in f.trials}
    if number not in by_number:
        raise ScenarioError(
            [
                f"--export {number}: the study {path} has no trial {number} (it has 0 to {len(f.trials) - 1})"
                if f.trials
                else f"--export {number}: the study {path} has no trial"
            ]
        )
    t = by_number[number]
    if set(t.params) != {p.key for p in spec.params}:
        raise ScenarioError(
            [
                f"--export {number}: trial {number} of {path} sets {', '.join(sorted(t.params))}, not "
                f"this command's parameters ({', '.join(p.key for p in spec.params)})"
            ]
        )
    vals = ", ".join(f"{o} {t.values[o]:.4g} {OBJECTIVES[o][1]}" for o in f.objectives if o in t.values)
    header = (
        f"{spec.source} with trial {number} of the study {path} (auvsim tune): "
        + ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}" for k, v in t.params.items())
        + (f"\nits objectives: {vals}" if vals else f"\nthe trial is {t.state.lower()}")
    )
    return exported_scenario(spec, t.params, header)
