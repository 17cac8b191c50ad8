"""One refinement over N axes reproduces what the two refiners of main 953c53b found.

tests/data/study_regions.json was recorded by the code before the refactor (``roa.py``'s
bisection, ``roa2d.py``'s quadtree): real sweeps (the paper's fig. 5 over the offset, with the
region of attraction alone and with every region followed, with one and two repetitions; a small
map over offset x initial pitch) and made-up landscapes (two configurations, two repetitions, a
region of two intervals; maps with configurations and with every region followed). For each, the
cases of every round, the regions, the tables' intervals and the maps must come out the same from
the one strategy (:mod:`auvsim.app.sweep.refine`), replaying the recorded verdicts: a case the
new code asks for that the recording does not hold fails the test at once.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import pytest

from auvsim.app import sweep as sw
from auvsim.app.sweep import cells, refine
from auvsim.app.sweep.resolution import Resolution
from auvsim.app.sweep.study import Study

FIXTURE = json.loads((Path(__file__).parent / "data" / "study_regions.json").read_text(encoding="utf-8"))
ENTRIES = {e["name"]: e for e in FIXTURE["entries"]}
FIGS = ("backward_duration_s", "state_bound_violation_max", "settling_time_s", "tv_beta_rad")


def spec_of(e) -> sw.SweepSpec:
    return sw.SweepSpec("x.yaml", "", {"seed": e["seed"]}, Path("."), e["axes"], e["seeds"])


def recorded_rows(spec, e) -> dict:
    """The recorded cases by key, as rows (values as the new code makes them, to compare)."""
    out = {}
    for key, values, rep, refined, verdict, figs in e["rows"]:
        summary = {f: (math.nan if v is None else v) for f, v in zip(FIGS, figs)}
        out[key] = (tuple(values), rep, refined, verdict, summary)
    return out


def replay(e):
    """The new refinement from the grid, each case's verdict the recorded one; the rounds' keys."""
    spec = spec_of(e)
    study = Study(spec, Resolution.from_json(json.dumps(e["resolution"])), refine=True)
    rec = recorded_rows(spec, e)

    def row(c):
        values, rep, refined, verdict, summary = rec[c.key]  # KeyError: a case today's code did not run
        assert (tuple(c.values), c.rep, c.refined) == (values, rep, refined), c
        return sw.Row(c, verdict, summary, "", 0.0)

    rows = {c.key: row(c) for c in study.grid()}
    rounds = []
    while batch := study.next_round(rows):
        assert len({c.key for c in batch}) == len(batch) and not {c.key for c in batch} & set(rows)
        rounds.append(sorted(c.key for c in batch))
        rows.update({c.key: row(c) for c in batch})
    return study, rows, rounds


@pytest.mark.parametrize("name", sorted(ENTRIES))
def test_the_one_refinement_reproduces_the_recorded_cases_and_regions(name):
    e = ENTRIES[name]
    study, rows, rounds = replay(e)
    assert rounds == e["rounds"]  # the same cases, round by round
    assert set(rows) == {r[0] for r in e["rows"]}
    state = sw.SweepState(study.spec, rows)
    assert json.loads(json.dumps(study.regions(state))) == e["regions"]  # the same edges, bit for bit
    roa = [
        {k: t.get(k) for k in ("config", "roa_grid", "grid_regions", "roa_refined", "roa_safe", "roa_smooth")}
        for t in sw.roa_table_rows(state)
    ]
    assert json.loads(json.dumps(roa)) == e["roa"]
    assert study.grid_equivalent() == e["grid_equivalent"]
    if "maps" in e:
        maps = study.maps(rows)
        assert json.loads(json.dumps(sw.maps_record(maps))) == e["maps"]
        assert [[list(c) for c in m.cells] for m in maps] == e["cells"]
        assert [m.cell_classes() for m in maps] == e["cell_classes"]
    else:
        assert study.maps(rows) == []


def test_the_recording_holds_boundaries_to_follow():
    """The recording is no trivial one: every entry refined, over one and two axes, with repetitions,
    configurations, and a region of more than one interval."""
    assert all(e["rounds"] for e in FIXTURE["entries"])
    assert {len(e["resolution"]["axes"]) for e in FIXTURE["entries"]} == {1, 2}
    assert any(e["seeds"] > 1 and len(e["axes"]) > len(e["resolution"]["axes"]) for e in FIXTURE["entries"])
    assert any(len(r["attraction"]) > 1 for e in FIXTURE["entries"] for r in e["regions"])
    assert any(e["name"].startswith("fig5") and e["seeds"] > 1 for e in FIXTURE["entries"])


def test_one_strategy_in_one_two_and_three_dimensions():
    """The same strategy over N = 1, 2, 3 axes: a ball |p|^2 < 2 on a coarse grid is refined where
    its boundary is, to the resolution there and only there, in every dimension."""

    def run(n, res):
        values = [[-3.0, 0.0, 3.0]] * n

        def label(p):
            return (sum(v * v for v in p) < 2.0,)

        strat = refine.Strategy(tuple(f"a{i}" for i in range(n)), (res,) * n)
        labels = {p: label(p) for p in itertools.product(*values)}
        for _ in range(20):
            need = refine.next_points(values, labels, strat)
            if not need:
                break
            assert not set(need) & set(labels)
            labels.update({p: label(p) for p in need})
        else:
            raise AssertionError("the refinement does not end")
        pending, leaves = cells.descend(values, labels, strat.resolution)
        index = cells.PointIndex(labels)
        assert pending == {}
        assert sum(cells.volume(c) for c in leaves) == pytest.approx(6.0**n)
        crossed = [c for c in leaves if cells.crossed(index, labels, c)]
        assert crossed and all(max(cells.sides(c)) <= res + 1e-9 for c in crossed)
        assert max(max(cells.sides(c)) for c in leaves) == 1.5  # far from the boundary the cells stay coarse
        return len(labels)

    counts = [run(n, 0.25) for n in (1, 2, 3)]
    assert counts[0] < counts[1] < counts[2] < 25**3 / 4  # far fewer than a full grid at the resolution


def test_the_origin_scope_follows_the_region_around_the_smallest_offset_only():
    # over the offset: in [-30, 5] and [12, 40]; the region around 0 m is [-30, 5]
    values = [[-40.0, -20.0, 0.0, 10.0, 20.0, 40.0, 60.0]]

    def label(p):
        return (-30 < p[0] < 5 or 12 < p[0] < 40,)

    def refine_to_end(scope):
        strat = refine.Strategy(("x",), (1.0,), scope=scope)
        labels = {(v,): label((v,)) for v in values[0]}
        while need := refine.next_points(values, labels, strat):
            labels.update({p: label(p) for p in need})
        return labels

    near = refine_to_end("origin")
    every = refine_to_end("all")
    runs = cells.intervals_of({p[0]: lab[0] for p, lab in near.items()})
    lo, hi = next(iv for iv in runs if iv[0] <= 0 <= iv[1])
    assert -30 < lo < -29 and 4 < hi < 5  # the region around 0 m to 1 m
    assert all(p[0] in values[0] or -40 < p[0] < -20 or 0 < p[0] < 10 for p in near)  # the others' edges left alone
    assert {p for p in every if 12 < p[0] < 13 or 39 < p[0] < 40}  # "all" follows them too
    assert set(near) < set(every)


def test_a_sweep_stopped_in_its_refinement_and_resumed_runs_the_recorded_cases(monkeypatch, tmp_path):
    """Through the driver: fig. 5 with two repetitions and every region followed, each case's verdict
    the recorded one; stopped in its refinement, then resumed, the file holds the recorded cases and
    regions."""
    import h5py
    from test_sweep import Interrupted, SerialExecutor

    import auvsim.app.runner as runner
    import auvsim.app.sweep.driver as driver

    e = ENTRIES["fig5_1d_seeds"]
    paper = Path(__file__).resolve().parents[1] / "scenarios" / "paper" / "fig5_ltv_const_50m.yaml"
    spec = sw.load_sweep(paper, "-40:300:10", [], 2)
    assert spec.axes == e["axes"] and spec.base["seed"] == e["seed"]
    recorded = {
        (values[0], sw.derive_seed(e["seed"], rep)): (verdict, figs) for _k, values, rep, _r, verdict, figs in e["rows"]
    }

    def fake(sc, base_dir, source, progress=None):
        verdict, figs = recorded[(round(sc.initial.offset_m, 9), sc.seed)]
        s = {"verdict": verdict, "headed_backward": "no", **{f: 0.0 for f in sw.ROW_FIGURES}, "qp_failures": 0}
        s.update({f: (math.nan if v is None else v) for f, v in zip(FIGS, figs)})
        return None, s, None

    monkeypatch.setattr(runner, "simulate_scenario", fake)
    # the cases' checks build the vehicle (seconds); what is tested here is the rounds, the file and --resume
    monkeypatch.setattr(driver, "validate_cases", lambda spec, cases: (0, None, []))
    res = Resolution.from_json(json.dumps(e["resolution"]))
    out = tmp_path / "fig5.h5"
    n_grid = sum(1 for r in e["rows"] if not r[3])
    with pytest.raises(Interrupted):
        sw.run_sweep(spec, out, SerialExecutor(stop_after=n_grid + 3), True, False, False, True, resolution=res)
    sw.run_sweep(spec, out, SerialExecutor(), True, True, False, True, resolution=res)
    with h5py.File(out, "r") as f:
        keys = {k.decode() for k in f["cases"]["key"]}
        assert f.attrs["complete"] == True  # noqa: E712
        assert json.loads(f.attrs["regions_json"]) == e["regions"]
        assert f.attrs["n_cases"] == len(e["rows"])
    assert keys == {r[0] for r in e["rows"]}


def test_a_sweep_without_the_offset_axis_has_configurations_and_nothing_to_refine():
    spec = sw.SweepSpec("x.yaml", "", {"seed": 0}, Path("."), {"controller.model": ["lti", "ltv"]}, 1)
    rows = {c.key: sw.Row(c, "converged", {f: 1.0 for f in FIGS}, "", 0.0) for c in sw.expand(spec)}
    assert [sw.config_of(spec, r.case) for r in rows.values()] == [("lti",), ("ltv",)]
    assert refine.split(spec, (sw.OFFSET_KEY,), next(iter(rows.values())).case) == (("lti",), ())
    state = sw.SweepState(spec, rows)
    assert [t["cases"] for t in sw.roa_table_rows(state)] == [1, 1] and sw.regions_record(state) == []
    assert Study(spec, refine=True).next_round(rows) == []
