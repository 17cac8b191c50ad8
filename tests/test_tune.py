"""``auvsim tune`` (issue 36): the search, its study file, resume, failed trials, bad input, the
cost up front, the front's report and the export. Tiny studies (a few trials of a few short
runs on a flat floor), in this process: no test here times anything."""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path

import numpy as np
import pytest
import yaml

from auvsim.app import sweep as sw
from auvsim.app.tune import study as ts
from auvsim.app.tune import trials as tt
from auvsim.app.tune.spec import load_tune
from auvsim.core.errors import OutputError, ScenarioError

# a short flat-floor LTI dive: a case costs a few hundredths of a second
TINY = {
    "name": "tiny",
    "duration_s": 40.0,
    "dt_s": 0.2,
    "seed": 3,
    "initial": {"offset_m": 4.0},
    "reference": {"altitude_m": 50.0},
    "seafloor": {"model": "flat"},
    "controller": {"model": "lti", "horizon_steps": 10, "weights": {"mode": "constant", "Pc": 150, "Rc": 10}},
}
OFFSETS, RES = "-4:12:8", 4.0  # offsets -4, 4, 12, bisected to 4 m
# the command's options of the tiny study, as the tests below pass them
REGION = ("--offsets", OFFSETS, "--resolution", RES)
PC, RC = ("--param", "controller.weights.Pc=20:1500:log"), ("--param", "controller.weights.Rc=1:100:log")


class Serial:
    """The sweep's cases one after the other in this process; ``fail(payload)`` may turn a case into
    an error result (a run that raised), ``stop_after`` raises KeyboardInterrupt (a Ctrl-C) once
    that many cases ran."""

    def __init__(self, fail=None, stop_after: int | None = None):
        self.fail, self.stop_after, self.ran = fail, stop_after, 0

    def run(self, payloads, on_result):
        for p in payloads:
            if self.stop_after is not None and self.ran >= self.stop_after:
                raise KeyboardInterrupt
            self.ran += 1
            if self.fail is not None and self.fail(p):
                on_result(
                    {
                        "key": p["key"],
                        "summary": None,
                        "trajectory": None,
                        "error": "RuntimeError: the plant blew up",
                        "wall_time_s": 0.0,
                    }
                )
            else:
                on_result(sw.run_case(p))


@pytest.fixture
def tiny(tmp_path):
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump(TINY))
    return p


def _spec(path, trials=3, seed=0, params=("controller.weights.Pc=20:1500:log", "controller.weights.Rc=1:100:log")):
    return load_tune(path, list(params), None, OFFSETS, RES, trials, seed, None)


def _trials(db: Path):
    con = sqlite3.connect(db)
    try:
        rows = con.execute("select trial_id, number, state, datetime_complete from trials order by number").fetchall()
        params = {}
        for tid, name, value in con.execute("select trial_id, param_name, param_value from trial_params"):
            params.setdefault(tid, {})[name] = value
    finally:
        con.close()
    return [(n, state, done, params.get(tid, {})) for tid, n, state, done in rows]


# -- bad input: exit 2, one line, before any case runs, nothing written -------------------------


@pytest.mark.parametrize(
    "args, says",
    [
        (["--param", "controller.weights.Pz=1:2"], "--param controller.weights.Pz: not a key of this scenario"),
        (["--param", "controller.weights.Pc=5:1"], "the range is empty"),
        (["--param", "controller.weights.Pc=-1:10"], "LOW -1 is outside the scenario schema"),
        (["--param", "controller.horizon_steps=5:900"], "HIGH 900 is outside the scenario schema"),
        (["--param", "controller.weights.Pc=0:10:log"], "a log range needs LOW > 0"),
        (["--param", "initial.offset_m=1:9"], "not a parameter"),
        (["--param", "controller.model=lti,fancy"], "choice 'fancy' is outside the scenario schema"),
        (["--objectives", "region,speed"], "unknown objective 'speed'"),
        (["--sampler", "grid"], "unknown sampler 'grid'"),
        (["--offsets", "3:3:1"], "two or more offsets"),
        (["--resolution", "0"], "--resolution: expected a number of metres > 0"),
        (["--export-to", "x.yaml"], "give --export N too"),
    ],
)
def test_bad_input_is_one_line_and_exit_2_with_nothing_written(cli, tiny, tmp_path, args, says):
    db = tmp_path / "s.db"
    res = cli("tune", tiny, "-o", db, "--trials", 2, *args)
    assert res.exit_code == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and says in lines[0], res.stderr
    assert not db.exists() and not ts.trials_dir(db).exists()


def test_a_file_that_cannot_take_the_study_is_refused_untouched(cli, tiny, tmp_path):
    other = tmp_path / "other.db"
    con = sqlite3.connect(other)
    con.execute("create table notes (text)")
    con.commit()
    con.close()
    text = tmp_path / "notes.txt"
    text.write_text("mine\n")
    before = other.read_bytes()
    for target, says in ((other, "an SQLite file that is not an optuna study"), (text, "not an SQLite file")):
        res = cli("tune", tiny, "-o", target, "--resume", "--offsets", OFFSETS)
        assert res.exit_code == 2 and says in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert other.read_bytes() == before and text.read_text() == "mine\n"
    # an optuna study of someone else's: named, refused, untouched
    import optuna

    foreign = tmp_path / "foreign.db"
    from sqlalchemy.pool import NullPool

    # without a pool, as auvsim opens its own: no connection left to the garbage collector (3.13 warns)
    theirs = optuna.storages.RDBStorage(f"sqlite:///{foreign}", engine_kwargs={"poolclass": NullPool})
    optuna.create_study(study_name="theirs", storage=theirs)
    before = foreign.read_bytes()
    res = cli("tune", tiny, "-o", foreign, "--resume", "--offsets", OFFSETS)
    assert res.exit_code == 2 and "a storage of another study ('theirs')" in res.stderr, res.stderr
    assert foreign.read_bytes() == before


def test_the_tune_block_is_read_and_checked(tmp_path):
    data = dict(
        TINY,
        tune={
            "params": {"controller.weights.Rc": [2, 50, "log"], "controller.horizon_steps": {"low": 5, "high": 20}},
            "objectives": ["region", "effort"],
            "offsets": "-4:12:8",
            "resolution": 2,
            "trials": 7,
            "seed": 11,
            "sampler": "tpe",
        },
    )
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    spec = load_tune(p, [], None, None, None, None, None, None)
    assert [(q.key, q.kind, q.low, q.high, q.log) for q in spec.params] == [
        ("controller.weights.Rc", "float", 2.0, 50.0, True),
        ("controller.horizon_steps", "int", 5, 20, False),
    ]
    assert (spec.objectives, spec.offsets, spec.resolution_m, spec.trials, spec.seed, spec.sampler) == (
        ["region", "effort"],
        [-4.0, 4.0, 12.0],
        2.0,
        7,
        11,
        "tpe",
    )
    assert spec.own_values == {"controller.weights.Rc": 10.0, "controller.horizon_steps": 10}
    # the command line wins over the block
    spec = load_tune(p, ["controller.weights.Pc=10:20"], "settling", None, None, 3, None, None)
    assert [q.key for q in spec.params] == ["controller.weights.Pc"] and spec.objectives == ["settling"]
    # without parameters: the weights the scenario's mode reads
    p.write_text(yaml.safe_dump(dict(TINY, controller=dict(TINY["controller"], weights={"mode": "state_dependent"}))))
    assert [q.key for q in load_tune(p, [], None, None, None, None, None, None).params] == [
        "controller.weights.Rc",
        "controller.weights.a",
        "controller.weights.b",
    ]
    data["tune"]["samples"] = 3
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ScenarioError, match=r"tune\.samples: unknown key"):
        load_tune(p, [], None, None, None, None, None, None)


# -- the study ----------------------------------------------------------------------------------


def test_a_study_of_three_trials(tiny, tmp_path):
    spec = _spec(tiny)
    db = tmp_path / "s.db"
    counts = tt.run_tune(spec, db, Serial(), False, False)
    assert counts == {"run": 3, "failed": 0, "resumed": 0, "total": 3}
    rows = _trials(db)
    assert [r[1] for r in rows] == ["COMPLETE"] * 3
    assert rows[0][3] == {"controller.weights.Pc": 150.0, "controller.weights.Rc": 10.0}  # the scenario's own first
    from auvsim.app.tune.report import load_front

    front = load_front(db)
    own = front.trials[0]
    assert own.role == "scenario" and own.front is not None
    # the objectives are what the trial's sweep file says
    import h5py

    with h5py.File(db.parent / "s.db.trials" / "trial-00000.h5", "r") as f:
        state, _ = sw.load_sweep_state(f, "trial-00000.h5")
        offs = {sw.offset_of(state.spec, r.case): r for r in state.rows.values()}
        regions = json.loads(f.attrs["regions_json"])[0]["attraction"]
    assert set(offs) >= {-4.0, 4.0, 12.0}  # the grid, and the bisection's cases
    hi = regions[0][1] if len(regions) == 1 else sum(b - a for a, b in regions)
    assert own.values["region"] == pytest.approx(hi if regions else 0.0)
    r4 = offs[4.0]
    assert r4.verdict == "converged"  # the paper's weights from 4 m: the settling time is the run's
    assert own.values["settling"] == pytest.approx(r4.summary["settling_time_s"]) and math.isfinite(
        own.values["settling"]
    )
    assert own.values["oscillation"] == pytest.approx(r4.summary["oscillation_rad"])


def _outcome(db: Path) -> list:
    """Each trial's number, state, parameters and objective values."""
    return [(t.number, t.state.name, t.params, t.values) for t in ts.load_study(db).get_trials(deepcopy=False)]


def test_the_same_seed_gives_the_same_trials(tiny, tmp_path):
    a, b, c = (tmp_path / n for n in ("a.db", "b.db", "c.db"))
    # five trials: a batch of four side by side (the first generation), then one asked from it
    tt.run_tune(_spec(tiny, trials=5, seed=5), a, Serial(), False, False)
    tt.run_tune(_spec(tiny, trials=5, seed=5), b, Serial(), False, False)
    tt.run_tune(_spec(tiny, trials=5, seed=6), c, Serial(), False, False)
    oa, ob, oc = _outcome(a), _outcome(b), _outcome(c)
    assert [o[1] for o in oa] == ["COMPLETE"] * 5
    assert oa == ob  # the same parameters and objective values (on other workers: the command's test below)
    assert oa[0][2] == oc[0][2] and [o[2] for o in oa[1:]] != [o[2] for o in oc[1:]]  # the own first, then draws


class Recording(Serial):
    """:class:`Serial`, noting for each call the trials (their values of Pc) whose cases it got."""

    def __init__(self):
        super().__init__()
        self.calls: list[set] = []

    def run(self, payloads, on_result):
        self.calls.append({p["data"]["controller"]["weights"]["Pc"] for p in payloads})
        super().run(payloads, on_result)


def test_the_trials_of_a_batch_run_side_by_side_on_one_executor(tiny, tmp_path):
    db = tmp_path / "s.db"
    ex = Recording()
    counts = tt.run_tune(_spec(tiny, trials=5, seed=1), db, ex, False, False)
    assert counts == {"run": 5, "failed": 0, "resumed": 0, "total": 5}
    pcs = [t.params["controller.weights.Pc"] for t in ts.load_study(db).get_trials(deepcopy=False)]
    calls = [c for c in ex.calls if c]
    assert calls[0] == set(pcs[:4])  # the first batch's grids in one call of the executor
    assert set(pcs[4:]) not in calls[:1] and any(c == {pcs[4]} for c in calls)  # the fifth trial after them
    trials = ts.load_study(db).get_trials(deepcopy=False)
    assert [t.user_attrs["batch_trials"] for t in trials] == [4, 4, 4, 4, 1]


def test_a_trial_whose_runs_fail_is_recorded_and_the_study_goes_on(tiny, tmp_path):
    db = tmp_path / "s.db"
    spec = _spec(tiny, trials=4, seed=1, params=("controller.weights.Pc=20:1500:log",))

    def fail(p):  # the runs of large input weights raise
        return p["data"]["controller"]["weights"]["Pc"] > 300

    counts = tt.run_tune(spec, db, Serial(fail=fail), False, False)
    rows = _trials(db)
    assert counts["total"] == 4 and counts["run"] + counts["failed"] == 4
    failed = [r for r in rows if r[3]["controller.weights.Pc"] > 300]
    assert failed and counts["failed"] == len(failed)  # the seed draws some: the test is not vacuous
    assert all(r[1] == "FAIL" for r in failed) and all(r[1] == "COMPLETE" for r in rows if r not in failed)
    from auvsim.app.tune.report import load_front

    reasons = {t.number: t.reason for t in load_front(db).trials if t.state == "FAIL"}
    assert all("RuntimeError: the plant blew up" in why and "failed" in why for why in reasons.values())


def test_an_interrupted_study_resumes_without_losing_a_trial(tiny, tmp_path):
    db = tmp_path / "s.db"
    spec = _spec(tiny, trials=6, seed=2)
    assert ts.batch_of(spec) == 4  # trials 0-3 run at once, then 4-5
    ref = tmp_path / "ref.db"
    tt.run_tune(_spec(tiny, trials=6, seed=2), ref, Serial(), False, False)
    first = sum(t.user_attrs["cases"] for t in ts.load_study(ref).get_trials(deepcopy=False)[:4])
    with pytest.raises(KeyboardInterrupt):  # a Ctrl-C in the middle of the second batch's sweeps
        tt.run_tune(spec, db, Serial(stop_after=first + 2), False, False)
    before = _trials(db)
    assert [r[1] for r in before] == ["COMPLETE"] * 4 + ["RUNNING"] * 2
    counts = tt.run_tune(_spec(tiny, trials=6, seed=2), db, Serial(), True, False)
    after = _trials(db)
    assert counts["resumed"] == 2 and [r[1] for r in after] == ["COMPLETE"] * 6
    assert after[:4] == before[:4]  # the finished trials were not run again
    assert [r[3] for r in after[4:]] == [r[3] for r in before[4:]]  # the interrupted ones: their values, numbers
    # the trials are those of the uninterrupted study: values, and objectives
    assert [r[3] for r in _trials(ref)] == [r[3] for r in after]
    from auvsim.app.tune.report import load_front

    assert [t.values for t in load_front(ref).trials] == [t.values for t in load_front(db).trials]
    # resuming with other options is another tune: refused, the study untouched
    with pytest.raises(OutputError, match="a study of another tune \\(its offsets differ"):
        tt.run_tune(
            load_tune(
                tiny,
                ["controller.weights.Pc=20:1500:log", "controller.weights.Rc=1:100:log"],
                None,
                "-4:20:8",
                RES,
                6,
                2,
                None,
            ),
            db,
            Serial(),
            True,
            False,
        )
    assert _trials(db) == after


# -- the cost up front, the report, the export ----------------------------------------------------


def test_dry_run_says_the_cases_of_a_trial_and_runs_nothing(cli, tiny, tmp_path):
    db = tmp_path / "s.db"
    res = cli("tune", tiny, "-o", db, "--trials", 5, "--offsets", "-4:28:8", "--resolution", 1, "--dry-run")
    assert res.exit_code == 0, res.stderr
    # 5 offsets (the scenario's 4 m among them), each edge bisected from 8 m to 1 m: 3 rounds x 2 edges
    assert "a trial: 11 cases (5 on the offset grid, up to 6 bisecting" in res.stdout
    assert "5 trials to run" in res.stdout and "the study: about" in res.stdout
    assert not db.exists()
    res = cli(
        "tune",
        tiny,
        "-o",
        db,
        "--param",
        "initial.pitch_rad=0:0.1",
        "--offsets",
        "0:30:10",
        "--resolution",
        1,
        "--dry-run",
    )
    # 0, 10, 20, 30 and the scenario's 4 m; the widest gap, 10 m, bisected to 1 m: 4 rounds x 2 edges
    assert res.exit_code == 0 and "a trial: 13 cases (5 on the offset grid, up to 8" in res.stdout, res.stdout


def test_the_report_of_a_study_and_the_export_of_a_trial(cli, tiny, tmp_path):
    db = tmp_path / "s.db"
    tt.run_tune(_spec(tiny, trials=3, seed=0), db, Serial(), False, False)
    res = cli("report", db, "--format", "md", "-o", tmp_path / "rep")
    assert res.exit_code == 0, res.stderr
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "Pareto front:" in md and "| trial | region [m] (max)".replace("[", "\\[").replace("]", "\\]") in md
    assert "scenario's own (paper's)" in md  # Pc 150, Rc 10: the paper's weights
    assert (tmp_path / "rep" / "pareto_front.png").read_bytes()[:4] == b"\x89PNG"
    res = cli("report", db, "-o", tmp_path / "rep-html")
    assert res.exit_code == 0 and "data:image/png;base64," in (tmp_path / "rep-html" / "report.html").read_text()

    rows = _trials(db)
    res = cli(
        "tune",
        tiny,
        "-o",
        db,
        *REGION,
        *PC,
        *RC,
        "--export",
        2,
    )
    assert res.exit_code == 0, res.stderr
    exported = yaml.safe_load(res.stdout)
    assert exported["controller"]["weights"]["Pc"] == rows[2][3]["controller.weights.Pc"]
    assert exported["controller"]["weights"]["Rc"] == rows[2][3]["controller.weights.Rc"]
    assert {k: v for k, v in exported.items() if k != "controller"} == {
        k: v for k, v in TINY.items() if k != "controller"
    }
    out = tmp_path / "trial2.yaml"
    res = cli(
        "tune",
        tiny,
        "-o",
        db,
        *REGION,
        *PC,
        *RC,
        "--export",
        2,
        "--export-to",
        out,
    )
    assert res.exit_code == 0 and yaml.safe_load(out.read_text()) == exported
    res = cli("validate", out)
    assert res.exit_code == 0, res.stderr
    res = cli(
        "tune",
        tiny,
        "-o",
        db,
        "--param",
        "controller.weights.Pc=20:1500:log",
        "--param",
        "controller.weights.Rc=1:100:log",
        "--export",
        9,
    )
    assert res.exit_code == 2 and "has no trial 9 (it has 0 to 2)" in res.stderr


# -- runs that stop once decided (simulation.stop_when_decided) ----------------------------------


def _both_ways(data: dict):
    from auvsim.app.runner import simulate
    from auvsim.scenario import scenario_from_dict

    runs = []
    for stop in (False, True):
        d = json.loads(json.dumps(data))
        d.setdefault("simulation", {})["stop_when_decided"] = stop
        runs.append(simulate(scenario_from_dict(d, "<test>")))
    return runs


def test_a_time_invariant_loop_stopped_once_decided_is_the_full_run_cut_short():
    # the true state, a flat floor: nothing in the loop depends on time
    data = dict(TINY, duration_s=60.0, estimator={"kind": "truth"}, metrics={"hold_s": 8.0})
    full, stopped = _both_ways(data)
    assert full.summary["verdict"] == stopped.summary["verdict"] == "converged"
    assert full.summary["end_detail"] == "ran for the whole duration" and full.summary["end_time_s"] == 60.0
    ts = full.summary["settling_time_s"]
    assert stopped.summary["settling_time_s"] == ts
    assert stopped.summary["end_time_s"] == pytest.approx(ts + 8.0)  # the hold window after settling, no more
    assert stopped.summary["end_detail"].startswith(
        f"stopped once decided (simulation.stop_when_decided): within 1 m for 8 s after settling at {ts:.1f} s"
    )
    n = stopped.trajectory.n
    assert n < full.trajectory.n
    for name in ("state", "beta_rad"):  # the same run, bit for bit, up to where it stopped
        a, b = np.asarray(getattr(full.trajectory, name)), np.asarray(getattr(stopped.trajectory, name))
        np.testing.assert_array_equal(a[: n - 1], b[: n - 1])


def test_a_run_that_does_not_settle_runs_its_whole_duration_and_auvsim_run_does_not_stop(cli, tmp_path):
    # large input weight: from 12 m the dive is too slow to settle in 20 s; both ways run 20 s
    data = dict(
        TINY,
        initial={"offset_m": 12.0},
        controller=dict(TINY["controller"], weights={"mode": "constant", "Pc": 1500, "Rc": 10}),
    )
    full, stopped = _both_ways(dict(data, duration_s=20.0))
    assert full.summary["verdict"] == stopped.summary["verdict"] == "not converged"
    assert stopped.summary["end_time_s"] == full.summary["end_time_s"] == 20.0
    # auvsim run: off unless the scenario says so
    p = tmp_path / "run.yaml"
    p.write_text(yaml.safe_dump(dict(TINY, estimator={"kind": "truth"})))
    res = cli("run", p, "-q", "-o", tmp_path / "run.h5")
    assert res.exit_code == 0, res.stderr
    import h5py

    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert f["summary"].attrs["end_detail"] == "ran for the whole duration"


def test_tune_runs_stop_once_decided(tiny, tmp_path):
    db = tmp_path / "s.db"
    tt.run_tune(_spec(tiny, trials=1), db, Serial(), False, False)
    (trial,) = ts.load_study(db).get_trials(deepcopy=False)
    regions = json.loads(trial.user_attrs["regions"])["attraction"]
    assert regions  # some cases converged: they stopped once decided, so the trial simulated less
    assert trial.user_attrs["simulated_s"] < trial.user_attrs["cases"] * TINY["duration_s"]


def test_a_sweeps_runs_stop_once_decided_by_default_with_the_full_runs_verdicts(tmp_path):
    """``auvsim sweep``'s default (issue 36): its runs stop once decided, unless ``--set
    simulation.stop_when_decided=false`` (or the scenario) says otherwise; on a small sweep of the
    paper's noisy loop (fig. 5: EKF, noisy floor), LTI and LTV, every case has the full run's verdict
    (the everyday check; all of figs. 3-7 and a map: the thorough test below)."""
    fig5 = Path(__file__).resolve().parents[1] / "scenarios" / "paper" / "fig5_ltv_const_50m.yaml"
    got = {}
    for name, sets in (("stopped", []), ("full", ["simulation.stop_when_decided=false"])):
        spec = sw.load_sweep(fig5, "20:140:120", ["controller.model=lti,ltv", *sets], None)
        state = sw.run_sweep(spec, tmp_path / f"{name}.h5", Serial(), True, False, False, False)
        got[name] = {tuple(r.case.values[:2]): r for r in state.rows.values()}
    stopped, full = got["stopped"], got["full"]
    assert set(stopped) == set(full) and len(full) == 4
    assert {k: r.verdict for k, r in stopped.items()} == {k: r.verdict for k, r in full.items()}
    assert {r.verdict for r in full.values()} >= {"converged", "diverged"}  # both kinds of end: not vacuous
    converged = [k for k, r in full.items() if r.verdict == "converged"]
    for k in converged:  # the full runs ran their 250 s; the stopped ones ended 20 s after settling
        assert full[k].summary["end_time_s"] == 250.0
        assert stopped[k].summary["end_time_s"] < 250.0
        assert stopped[k].summary["settling_time_s"] == full[k].summary["settling_time_s"]
    assert sum(r.summary["end_time_s"] for r in stopped.values()) < sum(r.summary["end_time_s"] for r in full.values())


@pytest.mark.thorough
def test_stopped_runs_give_the_full_runs_verdicts_on_the_paper_sweeps(tmp_path):
    """Every case of the paper's fig. 3-7 sweeps (offsets -40:150:10) and of fig. 3's map over the
    offset and the initial pitch, full and stopped: the same verdict in every case (minutes of
    runs: the thorough profile; benchmarks/stop_when_decided.py prints the numbers)."""
    import runpy

    mod = runpy.run_path(str(Path(__file__).resolve().parents[1] / "benchmarks" / "stop_when_decided.py"))
    assert mod["main"](["--map", "--json", str(tmp_path / "out.json")]) == 0
    rows = json.loads((tmp_path / "out.json").read_text())
    assert sum(r["cases"] for r in rows) >= 5 * 20 + 7 * 25


def test_other_objectives_and_the_tpe_sampler(tiny, tmp_path):
    db = tmp_path / "s.db"
    spec = load_tune(tiny, ["controller.weights.Pc=20:1500:log"], "effort,region", OFFSETS, RES, 2, 4, "tpe")
    assert spec.directions() == ["minimize", "maximize"]
    assert type(ts._sampler(spec, spec.population, 0)).__name__ == "TPESampler"
    tt.run_tune(spec, db, Serial(), False, False)
    trials = ts.load_study(db).get_trials(deepcopy=False)
    assert [t.state.name for t in trials] == ["COMPLETE", "COMPLETE"]
    for t in trials:
        every = json.loads(t.user_attrs["all_values"])
        assert t.values == [every["effort"], every["region"]] and every["effort"] > 0
    from auvsim.app.tune.report import front_table, load_front

    caption, header, rows = front_table(load_front(db))
    assert header[:3] == ["trial", "effort [rad] (min)", "region [m] (max)"] and rows


def test_the_command_runs_a_study_on_the_sweeps_worker_pool(cli, tiny, tmp_path):
    db = tmp_path / "s.db"
    res = cli(
        "tune",
        tiny,
        "-o",
        db,
        "--trials",
        5,
        *REGION,
        "--workers",
        2,
        "--param",
        "controller.weights.Pc=20:1500:log",
    )
    assert res.exit_code == 0, res.stderr
    assert "Pareto front:" in res.stdout
    assert "this run: 5 trials finished, 0 failed; the study holds 5 trials" in res.stderr
    rows = _trials(db)
    assert [r[1] for r in rows] == ["COMPLETE"] * 5 and rows[0][3] == {"controller.weights.Pc": 150.0}
    assert sorted(p.name for p in ts.trials_dir(db).iterdir()) == [f"trial-0000{i}.h5" for i in range(5)]
    # the same seed on other workers (the cases one at a time in this process): the same trials, the
    # same objective values (two batches: four trials side by side, then one asked from them)
    one = tmp_path / "one.db"
    tt.run_tune(
        load_tune(tiny, ["controller.weights.Pc=20:1500:log"], None, OFFSETS, RES, 5, 0, None),
        one,
        Serial(),
        False,
        False,
    )
    assert _outcome(one) == _outcome(db)
    # the same command again: the file exists; --resume with as many trials runs nothing more
    res = cli(
        "tune",
        tiny,
        "-o",
        db,
        "--trials",
        5,
        *REGION,
        *PC,
    )
    assert res.exit_code == 2 and "already exists; use --resume" in res.stderr
    res = cli(
        "tune",
        tiny,
        "-o",
        db,
        "--trials",
        5,
        *REGION,
        *PC,
        "--resume",
        "-q",
    )
    assert res.exit_code == 0 and "this run: 0 trials finished" in res.stderr and _trials(db) == rows


def test_force_replaces_the_study_and_its_trials_files_only(tiny, tmp_path):
    db = tmp_path / "s.db"
    tt.run_tune(_spec(tiny, trials=3), db, Serial(), False, False)
    folder = ts.trials_dir(db)
    (folder / "notes.txt").write_text("mine\n")
    (folder / "trial-7.h5").write_text("not one of auvsim's names\n")
    with pytest.raises(OutputError, match="already exists; use --resume"):
        tt.run_tune(_spec(tiny, trials=1), db, Serial(), False, False)
    tt.run_tune(_spec(tiny, trials=1), db, Serial(), False, True)
    assert [r[1] for r in _trials(db)] == ["COMPLETE"]
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt", "trial-00000.h5", "trial-7.h5"]


def test_a_tune_on_a_dask_cluster(cli, tiny, tmp_path):
    """``--scheduler``: the trials' cases on a real Dask cluster (a LocalCluster of one worker process,
    on free ports), the same trials and values as in this process; ``--dask`` is its other name."""
    from dask.distributed import LocalCluster

    db, one = tmp_path / "s.db", tmp_path / "one.db"
    args = [
        "tune",
        tiny,
        "-o",
        db,
        *REGION,
        *PC,
    ]
    cluster = LocalCluster(
        n_workers=1,
        processes=True,
        threads_per_worker=1,
        scheduler_port=0,
        dashboard_address="127.0.0.1:0",
        worker_dashboard_address=None,
        scheduler_kwargs={"dashboard": False},
    )
    try:
        res = cli(*args, "--trials", 3, "--scheduler", cluster.scheduler_address, "-q")
        assert res.exit_code == 0, res.stderr
        assert "this run: 3 trials finished, 0 failed" in res.stderr
        tt.run_tune(
            load_tune(tiny, ["controller.weights.Pc=20:1500:log"], None, OFFSETS, RES, 3, 0, None),
            one,
            Serial(),
            False,
            False,
        )
        assert _outcome(db) == _outcome(one)
        res = cli(*args, "--trials", 4, "--resume", "--dask", cluster.scheduler_address, "-q")
        assert res.exit_code == 0 and "this run: 1 trials finished" in res.stderr, res.stderr
        assert [o[1] for o in _outcome(db)] == ["COMPLETE"] * 4
    finally:
        cluster.close()
    res = cli(*args, "--trials", 4, "--scheduler", "tcp://a:1", "--dask", "tcp://a:1")
    assert res.exit_code == 2 and "--scheduler and --dask: the same option" in res.stderr, res.stderr
