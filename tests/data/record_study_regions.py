"""Record the refinement of main 953c53b as tests/data/study_regions.json (run with main on the path:
``PYTHONPATH=MAIN python tests/data/record_study_regions.py DIR tests/data/study_regions.json``, DIR
holding the sweep files the entries name, made by the commands in their "how").

Each entry: the sweep's axes/seeds/base seed, its resolution, every case that ran (key, values, rep,
refined, verdict, the four summary figures the regions read), the rounds of the refinement (the keys
each round asked for, replayed from the recorded verdicts with today's code), and the regions and
maps today's code finds. Real entries come from sweep files made by `auvsim sweep`; made-up ones
from the verdict functions below (tests/test_study_axes.py replays the recorded verdicts).
"""

import json
import math
import sys
from pathlib import Path

import h5py

from auvsim.app import sweep as sw
from auvsim.app.sweep import roa2d

OFF, PITCH = sw.OFFSET_KEY, "initial.pitch_rad"
FIGS = ("backward_duration_s", "state_bound_violation_max", "settling_time_s", "tv_beta_rad")


def nan_none(v):
    return None if isinstance(v, float) and math.isnan(v) else v


def row_rec(r):
    c = r.case
    return [c.key, list(c.values), c.rep, c.refined, r.verdict, [nan_none((r.summary or {}).get(f)) for f in FIGS]]


def replay(spec, verdict_of, res):
    """Today's refinement rounds from the grid, each case's row from ``verdict_of(case)``."""
    rows = {c.key: verdict_of(c) for c in sw.expand(spec)}
    rounds = []
    while True:
        batch = (
            sw.plane_refinement_round(spec, rows, res)
            if res.plane
            else sw.refinement_round(spec, rows, res.offset, res.follow)
        )
        if not batch:
            break
        rounds.append(sorted(c.key for c in batch))
        for c in batch:
            rows[c.key] = verdict_of(c)
    return rows, rounds


def entry(name, spec, rows, rounds, res, how):
    state = sw.SweepState(spec, rows)
    out = {
        "name": name,
        "how": how,
        "axes": spec.axes,
        "seeds": spec.seeds,
        "seed": spec.base.get("seed", 0),
        "resolution": json.loads(res.to_json()),
        "rows": [row_rec(r) for r in rows.values()],
        "rounds": rounds,
        "regions": sw.regions_record(state),
        "roa": [
            {k: t.get(k) for k in ("config", "roa_grid", "grid_regions", "roa_refined", "roa_safe", "roa_smooth")}
            for t in sw.roa_table_rows(state)
        ],
        "grid_equivalent": sw.grid_equivalent(spec, res),
    }
    if res.plane:
        maps = sw.region_maps(spec, rows, res)
        out["maps"] = sw.maps_record(maps)
        out["cells"] = [[list(c) for c in m.cells] for m in maps]
        out["cell_classes"] = [m.cell_classes() for m in maps]
    return json.loads(json.dumps(out))  # tuples as lists, as the test reads them back


def from_file(name, path, res, how):
    with h5py.File(path, "r") as f:
        state, facts = sw.load_sweep_state(f, str(path))
        assert facts["complete"], path
    spec, by_key = state.spec, state.rows

    def verdict_of(c):
        r = by_key[c.key]  # KeyError: today's replay asks for a case the real sweep did not run
        return sw.Row(c, r.verdict, r.summary, r.error, 0.0)

    rows, rounds = replay(spec, verdict_of, res)
    assert set(rows) == set(by_key), (name, len(rows), len(by_key))
    # the regions do not depend on the order the cases finished in
    assert sw.regions_record(sw.SweepState(spec, rows)) == sw.regions_record(state)
    return entry(name, spec, rows, rounds, res, how)


def landscape(attraction, safe, smooth, point):
    def verdict_of(c):
        p = point(c)
        conv = attraction(c, *p)
        verdict = ("converged" if smooth(c, *p) else "converged, oscillating") if conv else "diverged"
        summary = {
            "backward_duration_s": 0.0 if safe(c, *p) else 3.0,
            "state_bound_violation_max": math.nan,
            "settling_time_s": 1.0,
            "tv_beta_rad": 1.0,
        }
        return sw.Row(c, verdict, summary, "", 0.0)

    return verdict_of


def grid(start, stop, step):
    n = round((stop - start) / step)
    return [round(start + i * step, 9) for i in range(n + 1)]


def made_up():
    from pathlib import Path as P

    out = []
    # 1-D, two configurations, two repetitions, an attraction of two intervals, every region followed
    spec = sw.SweepSpec("x", "", {"seed": 7}, P("."), {OFF: grid(-40, 60, 10), "controller.model": ["lti", "ltv"]}, 2)
    edge = {"lti": 23.4, "ltv": 41.7}
    res = roa2d.Resolution(0.5, follow=roa2d.REGIONS)

    def att(c, x):
        m = c.values[1]
        return abs(x) < edge[m] and not (6.1 < x < 13.9) and not (m == "lti" and c.rep == 1 and x < -17.2)

    fn = landscape(att, lambda c, x: abs(x) < 14.2, lambda c, x: -21.7 < x < 19.1, lambda c: c.values[:1])
    rows, rounds = replay(spec, fn, res)
    out.append(entry("made_up_1d", spec, rows, rounds, res, "made up: tests/test_study_axes.py's landscape_1d"))
    # 1-D, the attraction alone, 0.1 m (fig. 3's grid, edges at +-28.3)
    spec = sw.SweepSpec("x", "", {"seed": 0}, P("."), {OFF: grid(-40, 200, 10)})
    res = roa2d.Resolution(0.1)
    fn = landscape(lambda c, x: abs(x) < 28.3, lambda c, x: True, lambda c, x: True, lambda c: c.values[:1])
    rows, rounds = replay(spec, fn, res)
    out.append(entry("made_up_1d_fine", spec, rows, rounds, res, "made up: |offset| < 28.3 m"))
    # 2-D with configurations and seeds (tests/test_roa2d.py's plane rounds)
    spec = sw.SweepSpec(
        "x",
        "",
        {"seed": 3},
        P("."),
        {OFF: grid(0, 40, 10), PITCH: [-0.2, 0.0, 0.2], "controller.model": ["lti", "ltv"]},
        2,
    )
    res = roa2d.Resolution(1.0, PITCH, 0.05)
    e2 = {"lti": 13.3, "ltv": 27.9}

    def att2(c, x, y):
        m = c.values[2]
        return x < e2[m] + 10 * y and not (m == "lti" and c.rep == 1 and x > e2[m] - 2)

    fn = landscape(att2, lambda c, x, y: True, lambda c, x, y: True, lambda c: c.values[:2])
    rows, rounds = replay(spec, fn, res)
    out.append(entry("made_up_2d_configs", spec, rows, rounds, res, "made up: tests/test_roa2d.py's plane rounds"))
    # 2-D, every region followed (tests/test_roa2d.py's follow test, on a sweep)
    spec = sw.SweepSpec("x", "", {"seed": 0}, P("."), {OFF: grid(-40, 40, 10), PITCH: grid(-0.6, 0.6, 0.2)})
    res = roa2d.Resolution(1.0, PITCH, 0.1, roa2d.REGIONS)
    fn = landscape(
        lambda c, x, y: abs(x) < 28.3 + 5 * y,
        lambda c, x, y: abs(x) < 12.2 + 10 * y,
        lambda c, x, y: -17.5 + 3 * y < x < 28.3 + 5 * y,
        lambda c: c.values[:2],
    )
    rows, rounds = replay(spec, fn, res)
    out.append(entry("made_up_2d_all", spec, rows, rounds, res, "made up: three tilted regions"))
    return out


if __name__ == "__main__":
    d = Path(sys.argv[1])
    entries = [
        from_file(
            "fig5_1d",
            d / "fig5_refine.h5",
            roa2d.Resolution(),
            "auvsim sweep scenarios/paper/fig5_ltv_const_50m.yaml --offsets -40:400:20 --refine --summary-only",
        ),
        from_file(
            "fig5_1d_all",
            d / "fig5_all.h5",
            roa2d.Resolution(follow=roa2d.REGIONS),
            "auvsim sweep scenarios/paper/fig5_ltv_const_50m.yaml --offsets -40:400:20 --refine "
            "--refine-regions all --summary-only",
        ),
        from_file(
            "fig5_1d_seeds",
            d / "fig5_seeds.h5",
            roa2d.Resolution(follow=roa2d.REGIONS),
            "auvsim sweep scenarios/paper/fig5_ltv_const_50m.yaml --offsets -40:300:10 --seeds 2 --refine "
            "--refine-regions all --summary-only",
        ),
        from_file(
            "small_2d",
            d / "small2d.h5",
            roa2d.Resolution(5.0, PITCH, 0.3),
            "auvsim sweep small2d.yaml (tests/test_roa2d.py's SMALL) --offsets 0:20:10 "
            "--set initial.pitch_rad=-0.3,0.3 --refine --resolution 5,initial.pitch_rad=0.3 --summary-only",
        ),
        *made_up(),
    ]
    text = json.dumps(
        {"recorded_by": "main 953c53b (roa.py, roa2d.py), before the one refinement over N axes", "entries": entries},
        separators=(",", ":"),
    )
    Path(sys.argv[2]).write_text(text + "\n", encoding="utf-8")
    print({e["name"]: (len(e["rows"]), len(e["rounds"])) for e in entries}, len(text))
