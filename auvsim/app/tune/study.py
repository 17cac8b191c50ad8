"""The study of ``auvsim tune``: an optuna multi-objective study (NSGA-II or TPE) in an SQLite
file, each trial a region-of-attraction sweep of the scenario with the trial's parameters set,
run by the sweep itself (:func:`auvsim.app.sweep.run_sweep`: its executors, its journal, its
bisection of the region's edges) into a sweep file of its own beside the study.

Resumable: a trial left running by an interrupted tune (Ctrl-C, a kill) is run again with the
same parameters on ``--resume``, its sweep resumed from its journal (its finished cases are
kept), and told to the study under its own number; finished trials are never run again.
Reproducible: the sampler that asks for each trial is seeded from the study's seed and the number
of trials so far, trials run one after the other (each one's cases in parallel), and every case of
a trial has the scenario's seed, so the same seed gives the same trials, interrupted and resumed or
not.
"""

from __future__ import annotations

import json
import math
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...core import interrupt
from ...core.errors import OutputError, ScenarioError
from .spec import OBJECTIVES, PAPER_WEIGHTS, Param, TuneSpec

STUDY_NAME = "auvsim-tune"
SPEC_ATTR = "auvsim_tune"  # the study's user attribute holding the tune's identity (TuneSpec.identity)
SQLITE_MAGIC = b"SQLite format 3\x00"


def _optuna():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)  # the command says what happens, not optuna's log
    return optuna


def trials_dir(study_path: Path) -> Path:
    """The folder of the trials' sweep files: ``study.db`` -> ``study.db.trials/``."""
    return study_path.with_name(study_path.name + ".trials")


def trial_file(study_path: Path, number: int) -> Path:
    return trials_dir(study_path) / f"trial-{number:05d}.h5"


def is_study_file(path: Path) -> bool:
    """Whether ``path`` is an SQLite file (a study, or something else in SQLite: see
    :func:`study_names`)."""
    try:
        with open(path, "rb") as fh:
            return fh.read(16) == SQLITE_MAGIC
    except OSError:
        return False


def study_names(path: Path) -> list[str]:
    """The names of the optuna studies in the SQLite file ``path``, read without writing to it;
    ``OutputError`` when it is not an optuna storage (optuna would add its tables to it)."""
    if not is_study_file(path):
        raise OutputError(f"{path}: not a study file of auvsim tune (not an SQLite file); give another -o")
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in con.execute("select name from sqlite_master where type = 'table'")}
            if not {"studies", "trials", "version_info"} <= tables:
                raise OutputError(f"{path}: an SQLite file that is not an optuna study; give another -o")
            return [r[0] for r in con.execute("select study_name from studies")]
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise OutputError(f"{path}: cannot read the study file ({exc})") from None


def _storage(path: Path):
    optuna = _optuna()
    return optuna.storages.RDBStorage(f"sqlite:///{path.resolve()}")


def load_study(path: Path):
    """The study of the file ``path`` (for ``--export`` and ``auvsim report``); ``ResultsError`` when it
    is none of auvsim's."""
    from ...core.errors import ResultsError

    if not path.is_file():
        raise ResultsError(f"{path}: no such study file")
    try:
        names = study_names(path)
    except OutputError as exc:
        raise ResultsError(str(exc)) from None
    if names != [STUDY_NAME]:
        raise ResultsError(f"{path}: not a study of auvsim tune (it holds {', '.join(map(repr, names)) or 'no study'})")
    study = _optuna().load_study(study_name=STUDY_NAME, storage=_storage(path))
    if SPEC_ATTR not in study.user_attrs:
        raise ResultsError(f"{path}: a study without auvsim tune's record ({SPEC_ATTR})")
    return study


def _sampler(spec: TuneSpec, population: int, n_existing: int):
    """The sampler that asks for trial ``n_existing``: seeded from the study's seed and that number
    (optuna's samplers keep nothing else between trials that the storage does not hold)."""
    optuna = _optuna()
    seed = (
        spec.seed
        if n_existing == 0
        else int(np.random.SeedSequence(entropy=spec.seed, spawn_key=(n_existing,)).generate_state(1)[0])
    )
    if spec.sampler == "tpe":
        return optuna.samplers.TPESampler(seed=seed)
    return optuna.samplers.NSGAIISampler(seed=seed, population_size=population)


def distribution(p: Param):
    d = _optuna().distributions
    if p.kind == "choice":
        return d.CategoricalDistribution(list(p.choices))
    if p.kind == "int":
        return d.IntDistribution(int(p.low), int(p.high), log=p.log)
    return d.FloatDistribution(float(p.low), float(p.high), log=p.log)


def _in_range(p: Param, v) -> bool:
    if p.kind == "choice":
        return v in p.choices
    return isinstance(v, (int, float)) and not isinstance(v, bool) and p.low <= v <= p.high


def check_study_file(spec: TuneSpec, path: Path, resume: bool, force: bool) -> dict | None:
    """Refuse (``OutputError``, exit 2) what ``-o`` names when it cannot take this tune, writing
    nothing: an existing file without ``--resume`` or ``--force``, a file that is not an optuna
    storage (optuna would add its tables to it), a storage of another study, a study of this
    command's scenario with other parameters, objectives, offsets, seed or sampler. Returns the
    stored record of the study that ``--resume`` goes on with (None for a new study)."""
    from ...results.runfile import check_output_path

    if not path.exists():
        check_output_path(path, False)
        return None
    if not (resume or force):
        raise OutputError(f"{path}: already exists; use --resume to go on with its study or --force to start again")
    names = study_names(path)
    if not resume:
        check_output_path(path, True)
        return None
    if names != [STUDY_NAME]:
        raise OutputError(
            f"{path}: a storage of another study ({', '.join(map(repr, names)) or 'no study'}); give another -o"
        )
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            row = con.execute(
                "select a.value_json from study_user_attributes a join studies s on a.study_id = "
                "s.study_id where s.study_name = ? and a.key = ?",
                (STUDY_NAME, SPEC_ATTR),
            ).fetchone()
        finally:
            con.close()
        stored = json.loads(json.loads(row[0])) if row else None
    except (sqlite3.Error, ValueError, TypeError) as exc:
        raise OutputError(f"{path}: cannot read the study file ({exc})") from None
    if not isinstance(stored, dict) or not isinstance(stored.get("identity"), dict):
        raise OutputError(f"{path}: a study without auvsim tune's record; give another -o")
    identity = spec.identity()
    differ = [k for k in identity if stored["identity"].get(k) != identity[k]]
    if differ:
        raise OutputError(
            f"{path}: a study of another tune (its {', '.join(differ)} differ from this command's); "
            "give the same scenario and options, or another -o"
        )
    return stored


def open_study(spec: TuneSpec, path: Path, resume: bool, force: bool):
    """Create the study file, or open it for ``--resume`` (:func:`check_study_file` first). A new
    study is given the scenario's own values of the parameters as its first trial, and the paper's
    weights (:data:`.spec.PAPER_WEIGHTS`) as its second when they differ and lie in the ranges."""
    stored = check_study_file(spec, path, resume, force)
    optuna = _optuna()
    if stored is not None:
        storage = _storage(path)
        return optuna.load_study(study_name=STUDY_NAME, storage=storage), storage, int(stored["population"])
    if path.exists():  # --force: the study and its trials' sweep files go; nothing else of the folder
        import re

        path.unlink()
        folder = trials_dir(path)
        if folder.is_dir():
            for f in folder.iterdir():  # the names this module gives (trial_file), regular files only
                if re.fullmatch(r"trial-\d{5}\.h5", f.name) and f.is_file() and not f.is_symlink():
                    f.unlink()
    storage = _storage(path)
    study = optuna.create_study(study_name=STUDY_NAME, storage=storage, directions=spec.directions())
    study.set_user_attr(
        SPEC_ATTR,
        json.dumps(
            {
                "identity": spec.identity(),
                "population": spec.population,
                "source": spec.source,
                "text": spec.text,
                "own_offset_m": spec.own_offset_m,
                "own_values": spec.own_values,
                "duration_s": spec.base.get("duration_s"),
            }
        ),
    )
    own = {p.key: spec.own_values.get(p.key) for p in spec.params}
    if all(_in_range(p, own[p.key]) for p in spec.params):
        study.enqueue_trial(own, user_attrs={"role": "scenario"})
    paper = {k: PAPER_WEIGHTS.get(k, v) for k, v in own.items()}
    if paper != own and all(_in_range(p, paper[p.key]) for p in spec.params):
        study.enqueue_trial(paper, user_attrs={"role": "paper"})
    return study, storage, spec.population


class TrialFailed(Exception):
    """A trial whose cases failed (or whose scenario was refused): recorded with the reason."""


class _Shared:
    """The sweep's executor, kept open across trials (each trial's :func:`run_sweep` would close it:
    a new pool per trial)."""

    def __init__(self, executor):
        self.inner = executor

    def run(self, payloads, on_result):
        return self.inner.run(payloads, on_result)

    def prepare(self):
        prepare = getattr(self.inner, "prepare", None)
        if prepare is not None:
            prepare()

    def close(self):
        pass


def objectives_of(spec: TuneSpec, state) -> tuple[list[float], dict]:
    """The objective values of a trial's finished sweep, and facts about it (its regions, the
    verdict at the scenario's own offset). Raises :class:`TrialFailed` naming the first case that
    failed to run."""
    from ...results.metrics import is_converged
    from ..sweep import OFFSET_KEY, roa_table_rows

    for row in state.rows.values():
        if row.error or row.verdict == "error":
            off = row.case.values[list(state.spec.axes).index(OFFSET_KEY)]
            raise TrialFailed(f"the case at offset {off:g} m failed: {row.error or 'error'}")
    entry = roa_table_rows(state)[0]
    ivs = entry["regions"]["attraction"]
    region = 0.0 if not ivs else (float(ivs[0][1]) if len(ivs) == 1 else float(sum(hi - lo for lo, hi in ivs)))
    own = [r for r in state.rows.values() if math.isclose(float(r.case.values[0]), spec.own_offset_m, abs_tol=1e-9)]
    if not own:
        raise TrialFailed(f"no case at the scenario's own offset {spec.own_offset_m:g} m")
    s = own[0].summary or {}
    duration = float(spec.base.get("duration_s", math.nan))
    settling = s.get("settling_time_s", math.nan)
    if not is_converged(own[0].verdict) or not isinstance(settling, (int, float)) or not math.isfinite(settling):
        settling = duration
    values = {
        "region": region,
        "settling": float(settling),
        "oscillation": float(s.get("oscillation_rad", math.nan)),
        "effort": float(s.get("tv_beta_rad", math.nan)),
    }
    out = [values[o] for o in spec.objectives]
    bad = [o for o, v in zip(spec.objectives, out) if not math.isfinite(v)]
    if bad:
        raise TrialFailed(f"the run at the scenario's own offset has no {', '.join(bad)} ({own[0].verdict})")
    simulated = sum(float((r.summary or {}).get("end_time_s", 0.0) or 0.0) for r in state.rows.values())
    top = max(float(r.case.values[0]) for r in state.rows.values())
    facts = {
        "regions": json.dumps(entry["regions"]),
        "own_verdict": own[0].verdict,
        "cases": len(state.rows),
        "region_at_grid_top": bool(ivs) and float(ivs[-1][1]) >= top,
        "simulated_s": simulated,
        "all_values": json.dumps(values),
    }
    return out, facts


def _sweep_spec(spec: TuneSpec, values: dict):
    from ..sweep import OFFSET_KEY, SweepSpec

    base = spec.scenario_with(values)
    sim = base.setdefault("simulation", {})
    if isinstance(sim, dict):  # runs that stop once decided, unless the scenario says otherwise
        sim.setdefault("stop_when_decided", True)
    return SweepSpec(spec.source, spec.text, base, spec.base_dir, {OFFSET_KEY: spec.offsets_of_trial()}, 1)


def evaluate(spec: TuneSpec, values: dict, out: Path, executor, resume: bool, allow_long: bool, progress=None):
    """One trial: the region sweep of the scenario with ``values``, refined to the resolution,
    written to ``out``; its objective values and facts (:func:`objectives_of`)."""
    from ...results.runfile import journal_path
    from ..sweep import Resolution, run_sweep

    sweep = _sweep_spec(spec, values)
    resume = resume and (out.exists() or journal_path(out).exists())  # the finished cases of its sweep are kept
    try:
        state = run_sweep(
            sweep,
            out,
            executor,
            True,
            resume,
            True,
            True,
            progress=progress,
            allow_long=allow_long,
            resolution=Resolution(offset=spec.resolution_m),
        )
    except ScenarioError as exc:  # this trial's values make a scenario the checks refuse (or too much work)
        raise TrialFailed("; ".join(exc.problems)) from None
    return objectives_of(spec, state)


@dataclass
class Progress:
    """What the command shows: ``study(done, total, best)`` after each trial (``best``: objective ->
    best value so far), ``trial(number, done, total)`` as a trial's cases finish."""

    study: object = None
    trial: object = None


def best_so_far(spec: TuneSpec, study) -> dict[str, float]:
    """The best value of each objective over the finished trials (each alone, not a front)."""
    optuna = _optuna()
    done = [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]
    out = {}
    for i, o in enumerate(spec.objectives):
        vals = [t.values[i] for t in done]
        if vals:
            out[o] = max(vals) if OBJECTIVES[o][0] == "maximize" else min(vals)
    return out


def run_tune(
    spec: TuneSpec,
    path: Path,
    executor,
    resume: bool,
    force: bool,
    allow_long: bool = False,
    progress: Progress | None = None,
) -> dict:
    """Run the study to ``spec.trials`` trials (finished or failed) in the file ``path``; returns
    counts. One writer per study file (its lock, :mod:`auvsim.results.outlock`)."""
    from ...results.outlock import output_lock

    optuna = _optuna()
    TS = optuna.trial.TrialState
    progress = progress or Progress()
    with output_lock(path):
        study, storage, population = open_study(spec, path, resume, force)
        study_id = storage.get_study_id_from_name(STUDY_NAME)

        def set_attrs(number: int, attrs: dict) -> None:
            tid = storage.get_trial_id_from_study_id_trial_number(study_id, number)
            for k, v in attrs.items():
                storage.set_trial_user_attr(tid, k, v)

        trials_dir(path).mkdir(exist_ok=True)
        shared = _Shared(executor)
        shared.prepare()
        counts = {"run": 0, "failed": 0, "resumed": 0}
        try:
            existing = study.get_trials(deepcopy=False)
            # trials left running by an interrupted tune: run again with their own numbers and values
            stale = [t for t in existing if t.state == TS.RUNNING]
            finished = sum(t.state in (TS.COMPLETE, TS.FAIL, TS.PRUNED) for t in existing)
            total = max(spec.trials, finished + len(stale))
            if progress.study:
                progress.study(finished, total, best_so_far(spec, study))
            todo = [(t.number, t.params) for t in stale]
            while True:
                interrupt.check()
                if todo:
                    number, values = todo.pop(0)
                    counts["resumed"] += 1
                    again = True
                else:
                    if finished >= total:
                        break
                    # a sampler seeded from the study's seed and the number of trials so far, made
                    # anew for each trial: what it draws depends on the study's history alone, so
                    # a resumed study asks what the uninterrupted one would have
                    study.sampler = _sampler(spec, population, len(study.get_trials(deepcopy=False)))
                    trial = study.ask({p.key: distribution(p) for p in spec.params})
                    number, values = trial.number, dict(trial.params)
                    again = False
                out = trial_file(path, number)
                set_attrs(number, {"sweep_file": str(out.relative_to(path.parent))})
                t0 = time.perf_counter()
                cb = (lambda d, n, f, number=number: progress.trial(number, d, n)) if progress.trial else None
                try:
                    vals, facts = evaluate(spec, values, out, shared, again, allow_long, cb)
                except TrialFailed as exc:
                    set_attrs(number, {"fail_reason": str(exc), "wall_time_s": time.perf_counter() - t0})
                    study.tell(number, state=TS.FAIL)
                    counts["failed"] += 1
                else:
                    set_attrs(number, {**facts, "wall_time_s": time.perf_counter() - t0})
                    study.tell(number, vals)
                    counts["run"] += 1
                finished += 1
                if progress.study:
                    progress.study(finished, total, best_so_far(spec, study))
        finally:
            close = getattr(executor, "close", None)
            if close is not None:
                close()
    counts["total"] = finished
    return counts


# -- the cost up front ------------------------------------------------------------------------

# the share of its duration a case of a tune simulates, its runs stopping once decided: measured on
# fig. 7's tune (docs/tune.md: trials of 27 cases of 250 s simulated 4349-5442 s, 64-81 %); the
# cases above the region run their whole duration, the converged ones stop
SIMULATED_SHARE = 0.75
CALIBRATION_SHARE = 0.2  # the dry run times a run of the scenario over this share of its duration
START_S = 12.0  # the command's start (its imports, the forkserver's warm-up, the first pool), measured


def time_a_case(spec: TuneSpec) -> float:
    """The wall time of one whole case of ``spec`` on this machine now: a run of the scenario with its
    own values over :data:`CALIBRATION_SHARE` of its duration, timed the second time (the first
    builds and warms what every worker has warm), scaled to the whole duration."""
    from ...scenario import scenario_from_dict
    from ..runner import simulate_scenario

    data = spec.scenario_with({p.key: spec.own_values.get(p.key) for p in spec.params})
    full = float(data.get("duration_s", 0.0) or 0.0)
    data["duration_s"] = max(float(data.get("dt_s", 0.2)) * 10, CALIBRATION_SHARE * full)
    sc = scenario_from_dict(data, spec.source)
    simulate_scenario(sc, spec.base_dir, spec.source)
    t0 = time.perf_counter()
    simulate_scenario(sc, spec.base_dir, spec.source)
    return (time.perf_counter() - t0) * full / data["duration_s"]


def cost_estimate(spec: TuneSpec, workers: int, path: Path | None = None, case_s: float | None = None) -> dict:
    """How many cases a trial costs and what the study should take: the grid (the offsets, with
    the scenario's own) and the bisection of the region's two edges to the resolution (one case
    per edge per round, the rounds one after the other), at the cost of a case: for ``--resume``
    the mean of the study's finished trials, else one run timed on this machine now
    (:func:`time_a_case`, or ``case_s``) times :data:`SIMULATED_SHARE`."""
    from ..sweep import validate_cases
    from ..sweep.spec import expand

    sweep = _sweep_spec(spec, {p.key: spec.own_values.get(p.key) for p in spec.params})
    cases = expand(sweep)
    validate_cases(sweep, cases)
    offs = spec.offsets_of_trial()
    widest = max(b - a for a, b in zip(offs, offs[1:]))
    rounds = max(0, math.ceil(math.log2(widest / spec.resolution_m))) if widest > spec.resolution_m else 0
    out = {"grid_cases": len(cases), "refine_cases": 2 * rounds, "cases_per_trial": len(cases) + 2 * rounds}
    remaining = spec.trials
    if path is not None and path.exists():
        try:
            study = load_study(path)
        except Exception:  # noqa: BLE001 - a file that is no study: --resume will say so; estimate afresh
            study = None
        if study is not None:
            trials = study.get_trials(deepcopy=False)
            timed = [t for t in trials if "wall_time_s" in t.user_attrs and "cases" in t.user_attrs]
            remaining = max(0, spec.trials - sum(t.state.is_finished() for t in trials))
            if timed:
                trial_s = float(np.mean([t.user_attrs["wall_time_s"] for t in timed]))
                return {
                    **out,
                    "trial_s": trial_s,
                    "trials": remaining,
                    "total_s": START_S + trial_s * remaining,
                    "basis": f"the mean of the study's {len(timed)} finished trials",
                }
    one = time_a_case(spec) if case_s is None else case_s
    per_case_s = one * SIMULATED_SHARE
    slots = math.ceil(len(cases) / max(1, workers)) + rounds * math.ceil(2 / max(1, workers))
    trial_s = per_case_s * slots
    return {
        **out,
        "trial_s": trial_s,
        "trials": remaining,
        "total_s": START_S + trial_s * remaining,
        "basis": (
            f"a run of the scenario timed here now, {one:.2f} s for its {spec.base.get('duration_s')} s, "
            f"{SIMULATED_SHARE:.0%} of which a case simulates on average (runs stop once decided), "
            f"{slots} case times a trial on {workers} workers, and {START_S:g} s to start"
        ),
    }
