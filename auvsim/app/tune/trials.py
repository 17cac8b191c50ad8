"""The trials of ``auvsim tune``: each trial a region-of-attraction sweep of the scenario with the
trial's parameters set, run by the sweep itself (:func:`auvsim.app.sweep.run_sweep`: its journal,
its bisection of the region's edges) into a sweep file of its own beside the study, its objectives
read from that sweep; several trials at once on one executor of the sweep's (:class:`Batch`).

Trials are asked in batches of a fixed size that the study keeps (NSGA-II's population: a
generation at a time), run at once, their cases side by side on the sweep's executor (the local
pool, or a Dask cluster), and told to the study when the whole batch has finished. Each trial of a
batch is asked by a sampler seeded from the study's seed and the number of trials so far, with the
study's history what it is whatever the number of workers: the same seed gives the same trials
on one worker or many, interrupted and resumed or not (every case of a trial has the scenario's
seed, so the same trial gives the same values).

Resumable: a trial left running by an interrupted tune (Ctrl-C, a kill) is run again with the
same parameters on ``--resume``, its sweep resumed from its journal (its finished cases are
kept), and told to the study under its own number; finished trials are never run again.
"""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from ...core import interrupt
from ...core.errors import ScenarioError
from .spec import OBJECTIVES, TuneSpec
from .study import STUDY_NAME, _optuna, _sampler, distribution, open_study, trial_file, trials_dir


class TrialFailed(Exception):
    """A trial whose cases failed (or whose scenario was refused): recorded with the reason."""


class ExecutorFailed(Exception):
    """The executor itself failed (a Dask cluster that cannot be reached): not one trial's fault,
    so the study stops with the executor's error (:attr:`error`)."""

    def __init__(self, error: BaseException):
        super().__init__(str(error))
        self.error = error


# -- several trials on one executor --------------------------------------------------------------


class _Request:
    def __init__(self, payloads: list[dict], on_result):
        self.payloads, self.on_result = payloads, on_result
        self.done = False
        self.error: BaseException | None = None


class _Slot:
    """What one trial's :func:`run_sweep` sees as its executor: ``run`` hands its cases to the
    batch and waits for their results. No ``prepare`` and no ``close``: the batch's executor is
    started before the trials and closed after them, not by each trial's sweep."""

    def __init__(self, batch: Batch, slot: int):
        self.batch, self.slot = batch, slot

    def run(self, payloads: list[dict], on_result) -> None:
        req = _Request(payloads, on_result)
        with self.batch.cond:
            if self.batch.failed is not None:  # the batch's own thread has stopped: no case runs
                raise self.batch.failed
            self.batch.requests[self.slot] = req
            self.batch.cond.notify_all()
            while not req.done:
                self.batch.cond.wait()
        if req.error is not None:
            raise req.error


class Batch:
    """Several trials' sweeps on one executor of the sweep's. Each trial's :func:`run_sweep` runs in
    a thread of its own; when every trial still going is waiting for cases (its grid, or its next
    bisection round), this thread runs all their cases in one call of the executor, so that the
    workers are kept busy across trials, and gives each result to its trial (in this thread, where
    the executor calls back: the trial's sweep file is written there). The executor is only ever
    called from this thread, one call at a time, as a sweep calls it."""

    def __init__(self, executor):
        self.executor = executor
        self.cond = threading.Condition()
        self.requests: dict[int, _Request] = {}
        self.active = 0
        self.failed: BaseException | None = None  # what stopped this thread's serving (a signal outside deferral)

    def run(self, jobs: list) -> list[tuple[object, BaseException | None]]:
        """Run ``job(executor)`` for each job at once, one thread each; returns per job its result
        or the exception it raised. A signal: the cases in flight are stopped (the executor raises
        ``KeyboardInterrupt``) and every trial gets it; those that had finished keep their result."""
        out: list = [(None, None)] * len(jobs)

        def body(i: int, job) -> None:
            try:
                out[i] = (job(_Slot(self, i)), None)
            except BaseException as exc:  # noqa: BLE001 - handed to the caller, which decides
                out[i] = (None, exc)
            finally:
                with self.cond:
                    self.active -= 1
                    self.cond.notify_all()

        self.active, self.failed = len(jobs), None
        threads = [threading.Thread(target=body, args=(i, j), name=f"auvsim-trial-{i}") for i, j in enumerate(jobs)]
        for t in threads:
            t.start()
        try:
            self._serve()
        except BaseException as exc:  # e.g. a KeyboardInterrupt here, outside interrupt.deferred: every trial stops
            with self.cond:
                self.failed = exc
                for req in self.requests.values():
                    req.error, req.done = exc, True
                self.requests = {}
                self.cond.notify_all()
            raise
        finally:
            for t in threads:
                t.join()
        return out

    def _take(self) -> dict[int, _Request] | None:
        """Wait until every running trial waits for cases; those requests (None: all ended)."""
        with self.cond:
            while self.active and len(self.requests) < self.active:
                self.cond.wait(0.1)  # a timeout: this (the main) thread handles the signals meanwhile
            if not self.active:
                return None
            taken, self.requests = self.requests, {}
            return taken

    def _serve(self) -> None:
        while True:
            taken = self._take()
            if taken is None:
                return
            error = KeyboardInterrupt() if interrupt.requested() else self._run_together(taken)
            with self.cond:
                for req in taken.values():
                    if req.error is None and error is not None:
                        req.error = error
                    req.done = True
                self.cond.notify_all()

    def _run_together(self, taken: dict[int, _Request]) -> BaseException | None:
        """The cases of ``taken`` in one call of the executor, each result to its own trial (a
        case's key is its trial's slot and its own key: trials share offsets, so their keys). A
        trial whose writer fails (a full disk) gets that error and no more results; the error of
        the executor itself goes to every trial."""
        payloads = [{**p, "key": f"{slot}/{p['key']}"} for slot, req in taken.items() for p in req.payloads]

        def on_result(result: dict) -> None:
            slot, _, key = str(result["key"]).partition("/")
            req = taken[int(slot)]
            if req.error is not None:
                return
            try:
                req.on_result({**result, "key": key})
            except Exception as exc:  # noqa: BLE001 - that trial's sweep raises it; the others go on
                req.error = exc

        try:
            if payloads:
                self.executor.run(payloads, on_result)
        except KeyboardInterrupt as exc:
            return exc
        except Exception as exc:  # noqa: BLE001 - the executor's own failure: the study stops with it
            return ExecutorFailed(exc)
        return None


# -- one trial ---------------------------------------------------------------------------------------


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


def sweep_spec(spec: TuneSpec, values: dict):
    """The sweep of a trial with ``values``: the scenario's offsets, its runs stopping once decided
    unless the scenario says otherwise."""
    from ..sweep import OFFSET_KEY, SweepSpec

    base = spec.scenario_with(values)
    sim = base.setdefault("simulation", {})
    if isinstance(sim, dict):
        sim.setdefault("stop_when_decided", True)
    return SweepSpec(spec.source, spec.text, base, spec.base_dir, {OFFSET_KEY: spec.offsets_of_trial()}, 1)


def evaluate(spec: TuneSpec, values: dict, out: Path, executor, resume: bool, allow_long: bool, progress=None):
    """One trial: the region sweep of the scenario with ``values``, refined to the resolution,
    written to ``out``; its objective values and facts (:func:`objectives_of`)."""
    from ...results.runfile import journal_path
    from ..sweep import Resolution, run_sweep

    sweep = sweep_spec(spec, values)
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


# -- the study ---------------------------------------------------------------------------------------


@dataclass
class Progress:
    """What the command shows: ``study(done, total, best)`` after each batch of trials (``best``:
    objective -> best value so far), ``trial(number, done, total)`` as a trial's cases finish and
    ``ended(number)`` once it has."""

    study: object = None
    trial: object = None
    ended: object = None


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
    """Run the study to ``spec.trials`` trials (finished or failed) in the file ``path``, a batch
    of trials at a time (:class:`Batch`); returns counts. One writer per study file (its lock,
    :mod:`auvsim.results.outlock`)."""
    from ...results.outlock import output_lock

    optuna = _optuna()
    TS = optuna.trial.TrialState
    progress = progress or Progress()
    executor.run([], lambda result: None)  # a Dask scheduler that cannot be reached: one line, before the file
    with output_lock(path):
        study, storage, population, batch_size = open_study(spec, path, resume, force)
        study_id = storage.get_study_id_from_name(STUDY_NAME)

        def set_attrs(number: int, attrs: dict) -> None:
            tid = storage.get_trial_id_from_study_id_trial_number(study_id, number)
            for k, v in attrs.items():
                storage.set_trial_user_attr(tid, k, v)

        trials_dir(path).mkdir(exist_ok=True)
        prepare = getattr(executor, "prepare", None)
        if prepare is not None:  # local workers: they start and warm while the first trials are asked
            prepare()
        counts = {"run": 0, "failed": 0, "resumed": 0}
        batch = Batch(executor)
        try:
            existing = study.get_trials(deepcopy=False)
            # trials left running by an interrupted tune: run again with their own numbers and values
            stale = [(t.number, t.params) for t in existing if t.state == TS.RUNNING]
            finished = sum(t.state in (TS.COMPLETE, TS.FAIL, TS.PRUNED) for t in existing)
            total = max(spec.trials, finished + len(stale))
            if progress.study:
                progress.study(finished, total, best_so_far(spec, study))
            dists = {p.key: distribution(p) for p in spec.params}
            while True:
                interrupt.check()
                if stale:  # first, as one batch: the study's history is then what it was before the stop
                    todo, stale, again = stale, [], True
                    counts["resumed"] += len(todo)
                else:
                    if finished >= total:
                        break
                    todo, again = [], False
                    for _ in range(min(batch_size, total - finished)):
                        # a sampler seeded from the study's seed and the number of trials so far, made
                        # anew for each trial: what it draws depends on the study's history alone
                        study.sampler = _sampler(spec, population, len(study.get_trials(deepcopy=False)))
                        trial = study.ask(dists)
                        todo.append((trial.number, dict(trial.params)))
                for number, _ in todo:
                    set_attrs(number, {"sweep_file": str(trial_file(path, number).relative_to(path.parent))})
                results = _run_batch(spec, path, todo, batch, again, allow_long, progress)
                stop = None
                for (number, _), (got, exc) in zip(todo, results):
                    if isinstance(exc, TrialFailed):
                        set_attrs(number, {"fail_reason": str(exc), **got})
                        study.tell(number, state=TS.FAIL)
                        counts["failed"] += 1
                    elif exc is not None:  # a signal, a full disk, the executor: the trial stays running
                        stop = stop or exc
                        continue
                    else:
                        vals, facts = got.pop("objectives")
                        set_attrs(number, {**facts, **got})
                        study.tell(number, vals)
                        counts["run"] += 1
                    finished += 1
                if progress.study:
                    progress.study(finished, total, best_so_far(spec, study))
                if stop is not None:
                    raise stop.error if isinstance(stop, ExecutorFailed) else stop
        finally:
            close = getattr(executor, "close", None)
            if close is not None:
                close()
    counts["total"] = finished
    return counts


def _run_batch(spec, path, todo, batch: Batch, again: bool, allow_long: bool, progress: Progress) -> list:
    """The trials ``todo`` (number, values) at once: per trial ``(attrs, None)`` with its objectives
    under ``"objectives"`` and its wall time, ``(attrs, TrialFailed)``, or ``(None, exception)``
    when it did not finish. The exception of the first trial that did not finish otherwise than by
    a signal is kept: a signal is only a stop."""
    n = len(todo)

    def job_of(number: int, values: dict):
        def job(executor):
            t0 = time.perf_counter()
            cb = (lambda d, t, f: progress.trial(number, d, t)) if progress.trial else None
            attrs = {"batch_trials": n}
            try:
                attrs["objectives"] = evaluate(spec, values, trial_file(path, number), executor, again, allow_long, cb)
            except TrialFailed as exc:
                exc.attrs = attrs
                raise
            finally:
                attrs["wall_time_s"] = time.perf_counter() - t0
                if progress.ended:
                    progress.ended(number)
            return attrs

        return job

    results = batch.run([job_of(number, values) for number, values in todo])
    out = []
    for got, exc in results:
        if isinstance(exc, TrialFailed):
            out.append((exc.attrs, exc))
        else:
            out.append((got, exc))
    return out
