"""Regions of attraction over two initial-state axes, and the resolution of ``--refine``.

The refinement itself on made-up regions (a half-plane, an ellipse, a bump that crosses a cell
whose corners agree): it terminates, reaches the resolution where the boundary is and only there,
needs far fewer points than a full grid at the resolution, and its areas bound the true one; the
resolution option of the command; the sweep file's records; a resume in the middle of the
refinement; and one small real sweep over offset x initial pitch, with its report and the API.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from test_sweep import SMALL as SWEEP_SMALL
from test_sweep import Interrupted, SerialExecutor

from auvsim.app import sweep as sw
from auvsim.app.sweep import executors, resolution, roa2d
from auvsim.app.sweep.cells import PointIndex
from auvsim.scenario import ScenarioError

OFF, PITCH = sw.OFFSET_KEY, "initial.pitch_rad"

# A small scenario converging from small offsets within its 30 s: tests/test_sweep.py's SMALL.
SMALL = dict(SWEEP_SMALL, name="small2d")


def small(tmp_path: Path, **changes) -> Path:
    data = yaml.safe_load(yaml.safe_dump(SMALL))
    data.update(changes)
    p = tmp_path / "small2d.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return p


def grid(start, stop, step):
    n = round((stop - start) / step)
    return [round(start + i * step, 9) for i in range(n + 1)]


def refine_to_end(xs, ys, inside, res, max_rounds=40):
    """Run the refinement of the plane ``xs`` x ``ys`` on the verdict function ``inside(x, y)``
    until it asks for nothing; returns (labels, rounds)."""
    labels = {(x, y): bool(inside(x, y)) for x in xs for y in ys}
    rounds = 0
    while True:
        need = roa2d.plane_round(xs, ys, labels, res)
        if not need:
            return labels, rounds
        rounds += 1
        assert rounds <= max_rounds, "the refinement does not terminate"
        assert not set(need) & set(labels), "a point asked for twice"
        labels.update({p: bool(inside(*p)) for p in need})


def members_of(labels):
    return {p: {"attraction": v, "safe": v, "smooth": v} for p, v in labels.items()}


def fine_grid_count(xs, ys, res):
    return (math.ceil((xs[-1] - xs[0]) / res[0] - 1e-9) + 1) * (math.ceil((ys[-1] - ys[0]) / res[1] - 1e-9) + 1)


def check_cells(xs, ys, labels, res, inside, samples=9):
    """The cells tile the box; a cell whose points disagree has sides at the resolution; inside a
    cell whose points agree, ``inside`` is that value everywhere (sampled on a 9 x 9 grid)."""
    cells = roa2d.leaves(xs, ys, labels, res)
    area = sum((c[1] - c[0]) * (c[3] - c[2]) for c in cells)
    assert area == pytest.approx((xs[-1] - xs[0]) * (ys[-1] - ys[0]))
    index = PointIndex(labels)
    crossed = 0
    for c in cells:
        vals = {labels[p] for p in index.points(c)}
        if len(vals) > 1:
            crossed += 1
            assert c[1] - c[0] <= res[0] + 1e-9 and c[3] - c[2] <= res[1] + 1e-9, c
        else:
            (v,) = vals
            for u in np.linspace(0, 1, samples):
                for w in np.linspace(0, 1, samples):
                    x, y = c[0] + u * (c[1] - c[0]), c[2] + w * (c[3] - c[2])
                    assert bool(inside(x, y)) == v, (c, x, y)
    return cells, crossed


# == the algorithm on made-up regions ==========================================================
def test_half_plane_is_resolved_where_its_boundary_is_and_only_there():
    xs, ys, res = grid(-40, 200, 10), grid(-0.6, 0.6, 0.1), (0.5, 0.05)

    def inside(x, y):  # a tilted boundary: x = 23.4 + 20 y
        return x < 23.4 + 20 * y

    labels, rounds = refine_to_end(xs, ys, inside, res)
    assert rounds == 5  # 10 m -> 0.3125 m in five halvings, 0.1 rad -> 0.05 rad in one
    cells, crossed = check_cells(xs, ys, labels, res, inside)
    assert crossed > 0
    n, full = len(labels), fine_grid_count(xs, ys, res)
    assert full == 481 * 25
    assert n <= full / 10, (n, full)
    # every row at the resolution of the second axis has the boundary bracketed to 0.3125 m
    for y in grid(-0.6, 0.6, 0.05):
        row = sorted((x, v) for (x, yy), v in labels.items() if abs(yy - y) < 1e-9)
        brackets = [(a, b) for (a, va), (b, vb) in zip(row, row[1:]) if va != vb]
        assert len(brackets) == 1, (y, brackets)
        ((a, b),) = brackets
        assert a < 23.4 + 20 * y <= b and b - a <= 0.3125 + 1e-9
    # the area: the true one lies within the bounds, the estimate within one boundary band of it
    _cells, areas, boundary, size = roa2d.map_plane(xs, ys, members_of(labels), res)
    true_area = sum((23.4 + 20 * y + 40) for y in np.linspace(-0.6, 0.6, 100001)) / 100001 * 1.2
    est, lo, hi = areas["attraction"]
    assert lo <= true_area <= hi and abs(est - true_area) <= 0.5 * (hi - lo)
    assert size == pytest.approx((0.3125, 0.05))
    # every boundary segment lies within one cell of the true line
    segs = np.array(boundary["attraction"])
    assert len(segs) >= 24
    for (x0, y0), (x1, y1) in segs:
        for x, y in ((x0, y0), (x1, y1)):
            assert abs(x - (23.4 + 20 * y)) <= 0.3125 + 20 * 0.05 + 1e-9


def test_ellipse_area_boundary_and_the_full_grid_at_the_resolution():
    xs, ys, res = grid(-40, 40, 10), grid(-0.6, 0.6, 0.2), (0.25, 0.025)

    def inside(x, y):
        return (x / 25.0) ** 2 + (y / 0.45) ** 2 < 1.0

    labels, _ = refine_to_end(xs, ys, inside, res)
    check_cells(xs, ys, labels, res, inside)
    full = fine_grid_count(xs, ys, res)
    assert len(labels) <= full / 8, (len(labels), full)
    _cells, areas, boundary, _ = roa2d.map_plane(xs, ys, members_of(labels), res)
    est, lo, hi = areas["attraction"]
    assert lo <= math.pi * 25 * 0.45 <= hi
    assert est == pytest.approx(math.pi * 25 * 0.45, rel=0.01)
    # the segments close round the ellipse: endpoints near it (in units of the semi-axes)
    for seg in boundary["attraction"]:
        for x, y in seg:
            assert abs(math.hypot(x / 25.0, y / 0.45) - 1.0) < 0.03
    # against the full grid at the resolution: every point outside the crossed cells is classed right
    cells = roa2d.leaves(xs, ys, labels, res)
    index = PointIndex(labels)
    cls = {c: {labels[p] for p in index.points(c)} for c in cells}
    for x in grid(-40, 40, 0.25):
        for y in grid(-0.6, 0.6, 0.025):
            c = next(c for c in cells if c[0] - 1e-9 <= x <= c[1] + 1e-9 and c[2] - 1e-9 <= y <= c[3] + 1e-9)
            if len(cls[c]) == 1:
                assert next(iter(cls[c])) == inside(x, y), (x, y)


def test_a_boundary_crossing_a_cell_whose_corners_agree_is_followed_through_its_side():
    # on the grid rows y = 0 and y = 1 the boundary is at x = 17; between them it bulges to x = 26,
    # through the cell [20, 30] x [0, 1], whose four corners lie outside the region
    xs, ys, res = grid(0, 40, 10), [0.0, 1.0], (0.5, 0.1)

    def edge(y):
        return 17 + 9 * math.exp(-(((y - 0.5) / 0.15) ** 2))

    def inside(x, y):
        return x < edge(y)

    labels, _ = refine_to_end(xs, ys, inside, res)
    assert all(not labels[(x, y)] for x in (20.0, 30.0) for y in (0.0, 1.0))
    assert any(v and x > 20 for (x, _y), v in labels.items())
    segs = [p for seg in roa2d.map_plane(xs, ys, members_of(labels), res)[2]["attraction"] for p in seg]
    assert max(x for x, _ in segs) == pytest.approx(26.0, abs=0.5)
    check_cells(xs, ys, labels, res, inside)


def test_nothing_to_refine_and_a_grid_already_at_the_resolution():
    xs, ys = grid(0, 40, 10), grid(0, 1, 0.5)
    assert roa2d.plane_round(xs, ys, {(x, y): True for x in xs for y in ys}, (0.5, 0.1)) == []
    labels = {(x, y): x < 15 for x in xs for y in ys}
    assert roa2d.plane_round(xs, ys, labels, (10, 0.5)) == []  # the grid is the resolution
    # only the offset is above the resolution: the cells split along it alone
    need = roa2d.plane_round(xs, ys, labels, (1.0, 0.5))
    assert need == sorted((15.0, y) for y in ys)


def test_the_refinement_depends_only_on_the_points_that_ran():
    # a round cut short (half its points ran, as when a sweep is killed) goes on from what ran and
    # ends at a resolved boundary
    xs, ys, res = grid(-40, 40, 10), grid(-0.6, 0.6, 0.2), (0.5, 0.05)

    def inside(x, y):
        return (x / 25.0) ** 2 + (y / 0.45) ** 2 < 1.0

    labels = {(x, y): inside(x, y) for x in xs for y in ys}
    need = roa2d.plane_round(xs, ys, labels, res)
    assert need == roa2d.plane_round(xs, ys, dict(labels), res)  # deterministic
    labels.update({p: inside(*p) for p in need[::2]})
    while need:
        need = roa2d.plane_round(xs, ys, labels, res)
        labels.update({p: inside(*p) for p in need})
    check_cells(xs, ys, labels, res, inside)


def test_boundary_segments_of_one_cell():
    rect = (0.0, 1.0, 0.0, 1.0)
    corners = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    # one corner inside: one segment between the midpoints of its two sides
    (seg,) = roa2d.boundary_segments(rect, corners, lambda p: p == (0.0, 0.0))
    assert sorted(seg) == [(0.0, 0.5), (0.5, 0.0)]
    # opposite corners inside (a saddle): two segments, each cutting one inside corner off
    segs = roa2d.boundary_segments(rect, corners, lambda p: p in ((0.0, 0.0), (1.0, 1.0)))
    assert sorted(sorted(s) for s in segs) == [[(0.0, 0.5), (0.5, 0.0)], [(0.5, 1.0), (1.0, 0.5)]]
    # a point on a side counts: the crossing is between it and its neighbour
    (seg,) = roa2d.boundary_segments(rect, corners + [(0.5, 0.0)], lambda p: p[0] <= 0.5 and p[1] == 0.0)
    assert sorted(seg) == [(0.0, 0.5), (0.75, 0.0)]
    assert roa2d.boundary_segments(rect, corners, lambda p: True) == []


# == the sweep's plane ===========================================================================
def fake_rows(spec, cases, verdict):
    return {
        c.key: sw.Row(
            c,
            verdict(c),
            {
                "settling_time_s": 1.0,
                "tv_beta_rad": 1.0,
                "backward_duration_s": 0.0,
                "state_bound_violation_max": math.nan,
            },
            "",
            0.0,
        )
        for c in cases
    }


def test_plane_rounds_of_a_sweep_with_configurations_and_seeds():
    spec = sw.SweepSpec(
        "x",
        "",
        {"seed": 3},
        Path("."),
        {OFF: grid(0, 40, 10), PITCH: [-0.2, 0.0, 0.2], "controller.model": ["lti", "ltv"]},
        2,
    )
    res = roa2d.Resolution(1.0, PITCH, 0.05)
    edge = {"lti": 13.3, "ltv": 27.9}

    def verdict(c):
        x, y, model = c.values
        ok = x < edge[model] + 10 * y and not (model == "lti" and c.rep == 1 and x > edge[model] - 2)
        return "converged" if ok else "diverged"

    rows = fake_rows(spec, sw.expand(spec), verdict)
    n_grid = len(rows)
    rounds = 0
    while True:
        batch = sw.plane_refinement_round(spec, rows, res)
        if not batch:
            break
        rounds += 1
        assert rounds < 20
        assert all(c.refined for c in batch) and len({c.key for c in batch}) == len(batch)
        assert not {c.key for c in batch} & set(rows)
        pts = {}
        for c in batch:
            pts.setdefault(c.values, set()).add(c.rep)
        assert all(reps == {0, 1} for reps in pts.values())  # every repetition of a new point
        rows.update(fake_rows(spec, batch, verdict))
    # pitch values off the grid are cases too, and the 1-D view per grid pitch sees the refined edges
    assert {c.case.values[1] for c in rows.values()} > {-0.2, 0.0, 0.2}
    maps = {m.config["controller.model"]: m for m in sw.region_maps(spec, rows, res)}
    # ltv: converged where x < 27.9 + 10 y; lti: repetition 1 fails from 11.3 m at every pitch, and a
    # point counts only when every repetition converged: x < min(13.3 + 10 y, 11.3)
    true_area = {
        "ltv": 0.4 * 27.9,
        "lti": sum(min(13.3 + 10 * y, 11.3) for y in np.linspace(-0.2, 0.2, 40001)) / 40001 * 0.4,
    }
    for model, m in maps.items():
        est, lo, hi = m.areas["attraction"]
        assert lo <= true_area[model] <= hi
        assert est == pytest.approx(true_area[model], abs=0.5 * (hi - lo))
        assert m.cell_size[0] <= 1.0 and m.cell_size[1] <= 0.05 + 1e-9
        assert m.grid_cases == 41 * 9 * 2 and m.cases == sum(1 for r in rows.values() if r.case.values[2] == model)
        rec = m.record()
        assert rec["axes"] == [OFF, PITCH] and rec["area_units"] == "m rad"
        assert json.loads(json.dumps(rec)) == rec
    assert sw.grid_equivalent(spec, res) == 41 * 9 * 2 * 2
    assert len(rows) - n_grid < sw.grid_equivalent(spec, res) / 4


def test_1d_resolution_bisects_to_the_tolerance():
    # fig. 3's grid: -40:200:10, edges at +-28.3: 10 m -> 0.078 m in seven halvings per edge
    spec = sw.SweepSpec("x", "", {"seed": 0}, Path("."), {OFF: grid(-40, 200, 10)})
    rows = fake_rows(spec, sw.expand(spec), lambda c: "converged" if abs(c.values[0]) < 28.3 else "diverged")
    rounds = 0
    while batch := sw.refinement_round(spec, rows, 0.1):
        rounds += 1
        rows.update(fake_rows(spec, batch, lambda c: "converged" if abs(c.values[0]) < 28.3 else "diverged"))
    assert rounds == 7 and len(rows) == 25 + 14
    lo, hi, below, above = sw.region(sw.offset_verdicts(spec, rows, ()))
    assert below < -28.3 < lo and lo - below <= 0.1 and hi < 28.3 < above and above - hi <= 0.1
    assert sw.grid_equivalent(spec, roa2d.Resolution(0.1)) == 2401
    assert sw.grid_equivalent(spec, roa2d.Resolution()) == 241


# == the resolution ==============================================================================
def spec_2d(**axes):
    return sw.SweepSpec("x", "", {"seed": 0}, Path("."), {OFF: grid(0, 40, 10), PITCH: [-0.2, 0.0, 0.2], **axes})


@pytest.mark.parametrize(
    "items, want",
    [
        (["0.1"], roa2d.Resolution(0.1)),
        ([f"{OFF}=0.25"], roa2d.Resolution(0.25)),
        (["0.5", f"{PITCH}=0.05"], roa2d.Resolution(0.5, PITCH, 0.05)),
        ([f"0.5,{PITCH}=0.05"], roa2d.Resolution(0.5, PITCH, 0.05)),
        ([f"{PITCH}=0.05"], roa2d.Resolution(1.0, PITCH, 0.05)),
    ],
)
def test_resolution_forms(items, want):
    assert sw.parse_resolution(items, spec_2d()) == want


@pytest.mark.parametrize(
    "items, message",
    [
        (["0"], "--resolution 0: expected a number > 0"),
        (["-1"], "expected a number > 0"),
        (["nan"], "expected a number > 0"),
        (["abc"], "expected a number > 0, got 'abc'"),
        (["1e-9"], "finer than auvsim resolves"),
        (["0.5,0.2"], "the offset's resolution is given twice"),
        ([f"{PITCH}="], "expected R (the offset's resolution, m) or KEY=R"),
        (["initial.heave_mps=0.1"], "initial.heave_mps is not an axis of the sweep; sweep it with --set"),
        (["controller.horizon_steps=2"], "must be an initial-state key"),
        ([f"{PITCH}=0.05", f"{PITCH}=0.1"], "the resolution of initial.pitch_rad is given twice"),
        ([f"{PITCH}=0.05", "initial.surge_mps=0.1"], "a region has two axes"),
    ],
)
def test_resolution_problems(items, message):
    spec = spec_2d(**{"initial.surge_mps": [1.0, 1.5]})
    with pytest.raises(ScenarioError) as exc:
        sw.parse_resolution(items, spec)
    assert any(message in p for p in exc.value.problems), exc.value.problems


def test_resolution_needs_an_offset_axis_and_numeric_second_values():
    spec = sw.SweepSpec("x", "", {"seed": 0}, Path("."), {PITCH: [0.0, 0.1]})
    with pytest.raises(ScenarioError, match="no offset axis"):
        sw.parse_resolution(["0.5"], spec)
    spec = sw.SweepSpec("x", "", {"seed": 0}, Path("."), {OFF: [0.0, 10.0], PITCH: [0.1]})
    with pytest.raises(ScenarioError, match="two or more numbers"):
        sw.parse_resolution([f"{PITCH}=0.05"], spec)
    spec = sw.SweepSpec("x", "", {"seed": 0}, Path("."), {OFF: [0.0], PITCH: [0.1, 0.2]})
    with pytest.raises(ScenarioError, match="two or more offsets"):
        sw.parse_resolution([f"{PITCH}=0.05"], spec)


def test_resolution_record_round_trip_and_damage():
    for r in (
        roa2d.Resolution(),
        roa2d.Resolution(0.5, PITCH, 0.05),
        roa2d.Resolution(0.5, PITCH, 0.05, ("attraction", "safe")),
    ):
        assert roa2d.Resolution.from_json(r.to_json()) == r
    assert json.loads(roa2d.Resolution(0.1).to_json()) == {"axes": {OFF: 0.1}}
    for bad in (
        "{",
        "[]",
        '{"axes": {}}',
        '{"axes": {"initial.offset_m": -1}}',
        '{"axes": {"initial.offset_m": 1, "a": 1, "b": 2}}',
        '{"axes": {"initial.offset_m": 1}, "follow": ["nowhere"]}',
    ):
        assert roa2d.Resolution.from_json(bad) is None, bad
    with pytest.raises(ValueError, match="names 'initial.heave_mps'"):
        roa2d.stored_resolution(roa2d.Resolution(0.5, "initial.heave_mps", 0.1).to_json(), spec_2d())
    assert roa2d.stored_resolution(None, spec_2d()) is None


# == the command, on a made-up landscape ==========================================================
def fake_simulate(edge):
    """A verdict by the offset and the initial pitch: converged where offset < edge(pitch)."""

    def fake(sc, base_dir, source, progress=None):
        ok = abs(sc.initial.offset_m) < edge(sc.initial.pitch_rad)
        s = {
            "verdict": "converged" if ok else "diverged",
            "headed_backward": "no",
            **{f: 0.0 for f in sw.ROW_FIGURES},
            "qp_failures": 0,
        }
        s["state_bound_violation_max"] = math.nan
        return None, s, None

    return fake


def test_2d_sweep_through_the_command_records_and_resumes(cli, monkeypatch, tmp_path):
    import auvsim
    import auvsim.app.runner as runner

    def edge(y):
        return 18.3 + 12.0 * y

    monkeypatch.setattr(runner, "simulate_scenario", fake_simulate(edge))
    p = small(tmp_path, reference={"altitude_m": 100.0})
    args = [
        "sweep",
        p,
        "--offsets",
        "-40:40:10",
        "--set",
        f"{PITCH}=-0.4,0,0.4",
        "--refine",
        "--resolution",
        f"0.5,{PITCH}=0.05",
        "--summary-only",
        "-q",
    ]
    # a sweep stopped in its refinement, then resumed, ends where one uninterrupted sweep ends
    out = tmp_path / "cut.h5"
    spec = sw.load_sweep(p, "-40:40:10", [f"{PITCH}=-0.4,0,0.4"], None)
    rr = roa2d.Resolution(0.5, PITCH, 0.05)
    with pytest.raises(Interrupted):
        sw.run_sweep(spec, out, SerialExecutor(stop_after=40), True, False, False, True, resolution=rr)
    with h5py.File(out, "r") as f:
        assert f.attrs["complete"] == False  # noqa: E712
        assert json.loads(f.attrs["refine_resolution_json"]) == {"axes": {OFF: 0.5, PITCH: 0.05}}
        assert f["cases"].shape[0] == 40
    monkeypatch.setattr(executors, "LocalExecutor", lambda workers: SerialExecutor())
    res = cli(*args, "-o", out, "--resume")
    assert res.exit_code == 0, res.stderr
    whole = tmp_path / "whole.h5"
    res_whole = cli(*args, "-o", whole)
    assert res_whole.exit_code == 0, res_whole.stderr

    def points(path):
        with h5py.File(path, "r") as f:
            rows = f["cases"][:]
            attrs = dict(f.attrs)
        return {(round(float(r[OFF]), 9), round(float(r[PITCH]), 9)): r["verdict"].decode() for r in rows}, rows, attrs

    cut_pts, cut_rows, attrs = points(out)
    whole_pts, _, _ = points(whole)
    # both resolved: the refinement asks for nothing more on either
    for pts in (cut_pts, whole_pts):
        labels = {k: v == "converged" for k, v in pts.items()}
        assert roa2d.plane_round(spec.axes[OFF], spec.axes[PITCH], labels, (0.5, 0.05)) == []
    assert attrs["complete"] == True  # noqa: E712
    assert attrs["n_cases"] == len(cut_rows) and attrs["n_grid_equivalent_cases"] == 161 * 17
    assert (~cut_rows["refined"]).sum() == 27 and len(cut_rows) < 161 * 17 / 4
    # the maps in the file, as the API returns them
    (m,) = auvsim.region_maps(out)
    assert m["axes"] == (OFF, PITCH) and m["area_units"] == "m rad" and m["cases"] == len(cut_rows)
    b = m["boundary"]["attraction"]
    assert b.ndim == 3 and b.shape[1:] == (2, 2) and len(b) > 20
    lo, hi = m["area_bounds"]["attraction"]
    true_area = 0.8 * 2 * 18.3  # |x| < 18.3 + 12 y over y in [-0.4, 0.4]: the tilt cancels
    assert lo <= true_area <= hi
    for (x0, y0), (x1, y1) in b:
        for x, y in ((x0, y0), (x1, y1)):
            assert abs(abs(x) - edge(y)) <= 0.5 + 12 * 0.05 + 1e-9
    # the command's tables: the regions' areas and what the refinement took
    assert "regions over the offset and initial.pitch_rad" in res.stdout
    assert f"refined to 0.5 m x 0.05 rad: {len(cut_rows)} cases; a grid at that resolution: {161 * 17}" in res.stdout
    # a resume of the complete sweep runs nothing
    ex = SerialExecutor()
    monkeypatch.setattr(executors, "LocalExecutor", lambda workers: ex)
    assert cli(*args, "-o", out, "--resume").exit_code == 0 and ex.ran == []
    # the state read back has the refined pitch values as they were run
    with h5py.File(out, "r") as f:
        state, facts = sw.load_sweep_state(f, str(out))
    assert {round(r.case.values[1], 9) for r in state.rows.values()} >= {-0.35, 0.05, 0.25}
    assert facts["refined_cases"] == len(cut_rows) - 27


def test_1d_resolution_through_the_command(cli, monkeypatch, tmp_path):
    import auvsim.app.runner as runner

    monkeypatch.setattr(runner, "simulate_scenario", fake_simulate(lambda y: 28.3))
    monkeypatch.setattr(executors, "LocalExecutor", lambda workers: SerialExecutor())
    p = small(tmp_path, reference={"altitude_m": 100.0})
    out = tmp_path / "r.h5"
    res = cli(
        "sweep", p, "--offsets", "-40:200:10", "--refine", "--resolution", "0.1", "--summary-only", "-o", out, "-q"
    )
    assert res.exit_code == 0, res.stderr
    with h5py.File(out, "r") as f:
        rows, attrs = f["cases"][:], dict(f.attrs)
    assert len(rows) == 39 and attrs["n_cases"] == 39 and attrs["n_grid_equivalent_cases"] == 2401
    assert json.loads(attrs["refine_resolution_json"]) == {"axes": {OFF: 0.1}}
    assert "region_maps_json" not in attrs
    vd = {float(r[OFF]): [r["verdict"].decode()] for r in rows}
    lo, hi, below, above = sw.region(vd)
    assert above - hi <= 0.1 and lo - below <= 0.1
    assert "refined to 0.1 m: 39 cases; a grid at that resolution: 2401 (1.6 %)" in res.stdout
    # without --resolution, --refine keeps its 1 m
    out1 = tmp_path / "r1.h5"
    assert cli("sweep", p, "--offsets", "-40:200:10", "--refine", "--summary-only", "-o", out1, "-q").exit_code == 0
    with h5py.File(out1, "r") as f:
        assert f["cases"].shape[0] == 25 + 8
        assert json.loads(f.attrs["refine_resolution_json"]) == {"axes": {OFF: 1.0}}


def test_resolution_option_problems(cli, tmp_path):
    p = small(tmp_path)
    res = cli("sweep", p, "--offsets", "0:20:10", "--resolution", "0.1", "-o", tmp_path / "x.h5", "-q")
    assert res.exit_code == 2
    assert "--resolution: the resolution that --refine refines to; give --refine too" in res.stderr
    res = cli(
        "sweep", p, "--offsets", "0:20:10", "--refine", "--resolution", f"{PITCH}=0.05", "-o", tmp_path / "x.h5", "-q"
    )
    assert res.exit_code == 2 and "initial.pitch_rad is not an axis of the sweep" in res.stderr
    assert not (tmp_path / "x.h5").exists()


# == a real sweep over offset x initial pitch, its report and the API ==========================
def test_real_2d_sweep_report_and_api(cli, tmp_path):
    import auvsim

    p = small(tmp_path)
    out = tmp_path / "real.h5"
    res = cli(
        "sweep",
        p,
        "--offsets",
        "0:20:10",
        "--set",
        f"{PITCH}=-0.3,0.3",
        "--refine",
        "--resolution",
        f"5,{PITCH}=0.3",
        "--summary-only",
        "--workers",
        "2",
        "-o",
        out,
        "-q",
    )
    assert res.exit_code == 0, res.stderr
    df, _ = auvsim.open_sweep(out)
    assert (~df["refined"]).sum() == 6 and df["refined"].sum() > 0
    (m,) = auvsim.region_maps(df)  # the DataFrame serves as well as the file
    assert m["grid_cases"] == 5 * 3 and m["cases"] == len(df)
    conv = df[df["verdict"].isin(["converged", "converged, oscillating"])]
    assert len(conv) and len(conv) < len(df)  # this small box holds a boundary
    lo, hi = m["area_bounds"]["attraction"]
    assert lo <= m["area"]["attraction"] <= hi <= 20 * 0.6
    # the report: the region map and the areas
    rep = tmp_path / "rep"
    res = cli("report", out, "-o", rep, "--format", "md")
    assert res.exit_code == 0, res.stderr
    text = (rep / "report.md").read_text(encoding="utf-8")
    assert "real_region_map.png" in text and (rep / "real_region_map.png").stat().st_size > 5000
    assert r"Regions over the offset and initial.pitch\_rad per configuration" in text  # Markdown escapes _
    assert r"attraction \[m rad\]" in text and "**Refinement**" in text
    # a damaged record of the resolution is refused with one line
    with h5py.File(out, "r+") as f:
        f.attrs["refine_resolution_json"] = json.dumps({"axes": {OFF: 1.0, "initial.heave_mps": 0.1}})
    res = cli("report", out, "-o", tmp_path / "rep2")
    assert res.exit_code == 2 and "names 'initial.heave_mps'" in res.stderr, res.stderr


# == the boundaries of the safe and smooth regions too (--refine-regions) =======================
def landscape_rows(spec, cases, attraction, safe, smooth):
    """Rows whose verdict and summary put each case in the regions the three functions of the
    offset (and the second value, if any) say."""
    out = {}
    for c in cases:
        p = c.values[:2] if len(c.values) > 1 and not isinstance(c.values[1], str) else c.values[:1]
        conv = attraction(*p)
        verdict = ("converged" if smooth(*p) else "converged, oscillating") if conv else "diverged"
        summary = {
            "backward_duration_s": 0.0 if safe(*p) else 3.0,
            "state_bound_violation_max": math.nan,
            "settling_time_s": 1.0,
            "tv_beta_rad": 1.0,
        }
        out[c.key] = sw.Row(c, verdict, summary, "", 0.0)
    return out


def test_1d_refinement_of_the_safe_and_smooth_boundaries():
    spec = sw.SweepSpec("x", "", {"seed": 0}, Path("."), {OFF: grid(-40, 40, 10)})
    fns = (lambda x: abs(x) < 28.3, lambda x: abs(x) < 14.2, lambda x: -21.7 < x < 19.1)

    def run(regions):
        rows = landscape_rows(spec, sw.expand(spec), *fns)
        while batch := sw.refinement_round(spec, rows, 0.5, regions):
            rows.update(landscape_rows(spec, batch, *fns))
        return rows

    def brackets(rows):
        i_off = 0
        out = {}
        for name in roa2d.REGIONS:
            lo, hi, below, above = sw.region(sw.roa.region_labels(list(rows.values()), i_off, name))
            out[name] = (lo - below, above - hi)
        return out

    only = brackets(run(("attraction",)))
    # the attraction's refinement alone leaves the others' brackets as the grid (or its own points) left them
    assert max(only["attraction"]) <= 0.5 and min(only["safe"]) == 10.0 and min(only["smooth"]) >= 5.0
    every = brackets(run(roa2d.REGIONS))
    assert all(max(b) <= 0.5 for b in every.values()), every


def test_2d_refinement_follows_the_regions_it_is_given():
    xs, ys, res = grid(-40, 40, 10), grid(-0.6, 0.6, 0.2), (0.5, 0.05)

    def member(x, y):
        return {"attraction": abs(x) < 28.3 + 5 * y, "safe": abs(x) < 12.2 + 10 * y, "smooth": abs(x) < 28.3 + 5 * y}

    def refine(follow):
        members = {(x, y): member(x, y) for x in xs for y in ys}
        while True:
            labels = {p: tuple(m[r] for r in follow) for p, m in members.items()}
            need = roa2d.plane_round(xs, ys, labels, res)
            if not need:
                return members
            members.update({p: member(*p) for p in need})

    def crossed_sizes(members, follow, region):
        cells, areas, _b, size = roa2d.map_plane(xs, ys, members, res, follow)
        index = PointIndex(members)
        widths = [c[1] - c[0] for c in cells if len({members[p][region] for p in index.points(c)}) > 1]
        return max(widths), areas[region], size

    only = refine(("attraction",))
    every = refine(roa2d.REGIONS)
    assert len(every) > len(only)
    w_only, (_e, lo_only, hi_only), _ = crossed_sizes(only, ("attraction",), "safe")
    w_every, (_e, lo_every, hi_every), size = crossed_sizes(every, roa2d.REGIONS, "safe")
    assert w_only == 10.0 and w_every <= 0.5 and size[0] <= 0.5
    true_safe = 2 * 12.2 * 1.2  # the tilt cancels over y in [-0.6, 0.6]
    assert lo_every <= true_safe <= hi_every and hi_every - lo_every < (hi_only - lo_only) / 5


def test_refine_regions_forms_and_problems(cli, tmp_path):
    assert roa2d.parse_regions("all") == roa2d.REGIONS
    assert roa2d.parse_regions("smooth, attraction") == ("attraction", "smooth")
    with pytest.raises(ScenarioError, match="expected all or some of attraction, safe, smooth"):
        roa2d.parse_regions("attraction,stable")
    p = small(tmp_path)
    res = cli("sweep", p, "--offsets", "0:20:10", "--refine-regions", "safe", "-o", tmp_path / "x.h5", "-q")
    assert res.exit_code == 2 and "--refine-regions: the regions whose boundaries --refine follows" in res.stderr
    res = cli("sweep", p, "--offsets", "0:20:10", "--refine", "--refine-regions", "stable", "-o", tmp_path / "x.h5")
    assert res.exit_code == 2 and "--refine-regions: expected all or some of" in res.stderr
    assert not (tmp_path / "x.h5").exists()


def test_api_resolution_is_checked_before_anything_runs(tmp_path):
    import auvsim

    p = small(tmp_path)
    out = tmp_path / "api.h5"
    with pytest.raises(ScenarioError, match="give refine=True too"):
        auvsim.run_sweep(p, offsets="0:20:10", resolution=0.5, output=out)
    with pytest.raises(ScenarioError, match="initial.pitch_rad is not an axis of the sweep"):
        auvsim.run_sweep(p, offsets="0:20:10", refine=True, resolution={PITCH: 0.05}, output=out)
    with pytest.raises(ScenarioError, match="refine_regions: expected all or some of"):
        auvsim.run_sweep(p, offsets="0:20:10", refine=True, refine_regions=["stable"], output=out)
    assert not out.exists()
    from auvsim.api import _resolution_items

    assert _resolution_items(0.5) == ["0.5"] and _resolution_items({PITCH: 0.05}) == [f"{PITCH}=0.05"]
    assert _resolution_items("0.5,initial.pitch_rad=0.05") == ["0.5,initial.pitch_rad=0.05"]


def test_report_of_a_2d_sweep_with_configurations(cli, monkeypatch, tmp_path):
    import auvsim.app.runner as runner

    monkeypatch.setattr(runner, "simulate_scenario", fake_simulate(lambda y: 12.3 + 10 * y))
    monkeypatch.setattr(executors, "LocalExecutor", lambda workers: SerialExecutor())
    p = small(tmp_path)
    out = tmp_path / "cfg.h5"
    res = cli(
        "sweep",
        p,
        "--offsets",
        "-20:20:10",
        "--set",
        f"{PITCH}=-0.2,0.2",
        "--set",
        "controller.weights.mode=constant,state_dependent",
        "--refine",
        "--resolution",
        f"2,{PITCH}=0.1",
        "--summary-only",
        "-o",
        out,
        "-q",
    )
    assert res.exit_code == 0, res.stderr
    lines = [ln for ln in res.stdout.splitlines() if ln.split()[:1] in (["constant"], ["state_dependent"])]
    assert len(lines) == 2  # one line of areas per configuration (the second axis is no configuration)
    rep = tmp_path / "rep"
    res = cli("report", out, "-o", rep, "--format", "md")
    assert res.exit_code == 0, res.stderr
    text = (rep / "report.md").read_text(encoding="utf-8")
    table = text.split(r"Regions over the offset and initial.pitch\_rad per configuration", 1)[1].split("**")[1]
    assert r"| constant |" in table and r"| state\_dependent |" in table
    assert (rep / "cfg_region_map.png").is_file()


def test_the_refinement_stops_at_the_bound_on_refined_cases(monkeypatch, tmp_path):
    import auvsim.app.runner as runner

    monkeypatch.setattr(runner, "simulate_scenario", fake_simulate(lambda y: 12.3 + 10 * y))
    monkeypatch.setattr(resolution, "MAX_CASES", 12)  # a bound the second round passes
    p = small(tmp_path)
    spec = sw.load_sweep(p, "-20:20:10", [f"{PITCH}=-0.2,0.2"], None)
    out = tmp_path / "cap.h5"
    state = sw.run_sweep(
        spec, out, SerialExecutor(), True, False, False, True, resolution=roa2d.Resolution(0.5, PITCH, 0.05)
    )
    refined = sum(r.case.refined for r in state.rows.values())
    assert 0 < refined <= 12
    assert any("the refinement stopped" in n and "at most 12" in n for n in state.notes), state.notes
    with h5py.File(out, "r") as f:
        assert f.attrs["complete"] == True and f["cases"].shape[0] == 10 + refined  # noqa: E712
