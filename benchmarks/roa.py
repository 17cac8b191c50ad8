"""Adaptive region-of-attraction sweeps against the full grid at the same resolution, 1-D and 2-D.

    python benchmarks/roa.py [--workers 2] [--scenarios fig3,fig6] [--only 1d|2d|both]
                             [--no-full-2d | --sample N]

For each scenario (the paper's fig. 3, LTI, and fig. 6, LTV with the state-dependent weight),
on the offsets -40:200:10 m:

- 1-D: ``--refine --resolution 0.1`` (the boundary of the region of attraction), and with
  ``--refine-regions all`` (also the safe and smooth regions'), against a full grid at 0.1 m
  (2,401 cases); each refined edge of the region of attraction is checked against a 0.05 m grid
  from 1 m below to 1 m above it;
- 2-D: the same offsets x initial pitch -0.6:0.6:0.1 rad, ``--refine --resolution
  0.5,initial.pitch_rad=0.05`` (and with ``--refine-regions all``), against a full grid at 0.5 m x
  0.05 rad (481 x 25 = 12,025 cases; ``--sample N``: N of its points drawn at random, the grid's
  wall time scaled from them; ``--no-full-2d``: none). Each grid point is checked against each map:
  per region, a point in a cell whose cases agree must agree with them; the points in cells the
  region's boundary crosses are counted apart.

Every sweep runs in this process through the library (``auvsim.app.sweep.run_sweep``,
``--summary-only``), each with its own pool of ``--workers`` local workers (its start included
in its wall time), after a one-case warm-up.
"""

from __future__ import annotations

import argparse
import bisect
import math
import random
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_lines  # noqa: E402

from auvsim.app.sweep import (
    OFFSET_KEY,
    LocalExecutor,
    load_sweep,
    parse_resolution,
    region_maps,  # noqa: E402
    roa_table_rows,
    run_sweep,
)
from auvsim.app.sweep.roa2d import REGIONS, _Index, _memberships, grid_equivalent  # noqa: E402
from auvsim.results.metrics import is_converged  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = {
    "fig3": ROOT / "scenarios/paper/fig3_lti_const_50m.yaml",
    "fig6": ROOT / "scenarios/paper/fig6_ltv_sdw_50m.yaml",
}
OFFSETS = "-40:200:10"
PITCH_KEY = "initial.pitch_rad"
PITCHES = [round(-0.6 + 0.1 * i, 9) for i in range(13)]
RES_1D = 0.1
RES_2D = (0.5, 0.05)
CHECK_STEP, CHECK_HALF = 0.05, 1.0  # the 1-D check: a 0.05 m grid from 1 m below to 1 m above each edge


def log(s: str) -> None:
    print(s, flush=True)


def sweep(path: Path, out: Path, workers: int, offsets, sets=(), resolution=None, follow=REGIONS[:1]):
    """Run one sweep (refined when ``resolution`` is given); ``offsets`` is START:STOP:STEP or a
    list. Returns (state, wall s, spec, resolution)."""
    spec = load_sweep(path, offsets if isinstance(offsets, str) else "0:0:1", list(sets), None)
    if not isinstance(offsets, str):
        spec.axes = {OFFSET_KEY: [float(v) for v in offsets], **{k: v for k, v in spec.axes.items() if k != OFFSET_KEY}}
    res = parse_resolution(resolution, spec, follow=follow) if resolution else None
    t0 = time.perf_counter()
    state = run_sweep(
        spec,
        out,
        LocalExecutor(workers),
        summary_only=True,
        resume=False,
        force=True,
        refine=res is not None,
        resolution=res,
    )
    return state, time.perf_counter() - t0, spec, res


def _transitions(state) -> list[tuple[float, float]]:
    """Along a 1-D sweep's sorted offsets, each change between converged and not: (converged, not)."""
    by = sorted((r.case.values[0], is_converged(r.verdict)) for r in state.rows.values())
    return [(a, b) if ok_a else (b, a) for (a, ok_a), (b, ok_b) in zip(by, by[1:]) if ok_a != ok_b]


def _iv(r) -> str:
    return "none" if r is None else f"[{r[0]:g}, {r[1]:g}]"


def one_d(name, path, tmp, workers) -> None:
    state, wall, spec, res = sweep(path, tmp / f"{name}-1d.h5", workers, OFFSETS, resolution=[str(RES_1D)])
    n = len(state.rows)
    (entry,) = roa_table_rows(state)
    lo, hi, below, above = entry["roa_refined"]
    full, full_wall, _s, _r = sweep(path, tmp / f"{name}-1d-grid.h5", workers, f"-40:200:{RES_1D}")
    (fentry,) = roa_table_rows(full)
    grid_n = len(full.rows)
    assert grid_n == grid_equivalent(spec, res)
    log(
        f"{name} 1-D at {RES_1D} m, attraction: {n} cases in {wall:.1f} s; full grid {grid_n} cases in "
        f"{full_wall:.1f} s: {n / grid_n:.1%} of the cases, {wall / full_wall:.1%} of the wall time"
    )
    log(
        f"  region of attraction: adaptive {_iv(entry['roa_refined'])} (failing {below} / {above}), "
        f"grid {_iv(fentry['roa_grid'])} (failing {fentry['roa_grid'][2] if fentry['roa_grid'] else None} / "
        f"{fentry['roa_grid'][3] if fentry['roa_grid'] else None})"
    )
    for edge, beyond in ((lo, below), (hi, above)):
        if beyond is None:
            log(f"  edge {edge:g}: no failure beyond it on the grid (nothing to check)")
            continue
        mid = 0.5 * (edge + beyond)
        k = round(CHECK_HALF / CHECK_STEP)
        offs = sorted({round(mid + CHECK_STEP * (i - k), 9) for i in range(2 * k + 1)})
        win, win_wall, _s, _r = sweep(path, tmp / f"{name}-check.h5", workers, offs)
        trans = _transitions(win)
        near = min(trans, key=lambda t: abs(0.5 * (t[0] + t[1]) - mid)) if trans else None
        err = abs(0.5 * (near[0] + near[1]) - mid) if near else math.nan
        log(
            f"  edge bracket [{min(edge, beyond):g}, {max(edge, beyond):g}] (midpoint {mid:.4f}); 0.05 m grid "
            f"{offs[0]:g}..{offs[-1]:g} ({len(offs)} cases, {win_wall:.1f} s): transitions (converged, not) "
            f"{[(round(a, 4), round(b, 4)) for a, b in trans]}; the nearest one's midpoint is {err:.3f} m away"
        )
    allr, wall_all, _s, _r = sweep(
        path, tmp / f"{name}-1d-all.h5", workers, OFFSETS, resolution=[str(RES_1D)], follow=REGIONS
    )
    (aentry,) = roa_table_rows(allr)
    log(
        f"{name} 1-D at {RES_1D} m, all three regions: {len(allr.rows)} cases in {wall_all:.1f} s "
        f"({len(allr.rows) / grid_n:.1%} of the grid's cases); safe {_iv(aentry['roa_safe'])} vs the grid's "
        f"{_iv(fentry['roa_safe'])}, smooth {_iv(aentry['roa_smooth'])} vs {_iv(fentry['roa_smooth'])}"
    )


def _locator(cells):
    """A function (x, y) -> the cell holding it, by the cells' lower-left corners."""
    by_x = sorted(cells)
    x0s = [c[0] for c in by_x]
    widest = max(c[1] - c[0] for c in cells)

    def find(x, y):
        for i in range(bisect.bisect_right(x0s, x + 1e-9) - 1, -1, -1):
            c = by_x[i]
            if c[0] < x - widest - 1e-9:
                break
            if c[0] - 1e-9 <= x <= c[1] + 1e-9 and c[2] - 1e-9 <= y <= c[3] + 1e-9:
                return c
        return None

    return find


def _check_map(m, truth: dict) -> str:
    """Per region: grid points in cells whose cases agree and disagree with them, and those in
    cells the region's boundary crosses."""
    index = _Index(m.points)
    find = _locator(m.cells)
    pts_of = {c: index.points(c) for c in m.cells}
    out = []
    for region in REGIONS:
        wrong = crossed = 0
        for p, mem in truth.items():
            c = find(*p)
            vals = {m.points[q][region] for q in pts_of.get(c, [])}
            if len(vals) != 1:
                crossed += 1
            elif vals.pop() != mem[region]:
                wrong += 1
        out.append(f"{region} {wrong} wrong, {crossed} in crossed cells")
    return "; ".join(out)


def two_d(name, path, tmp, workers, full: bool, sample: int) -> None:
    sets = [f"{PITCH_KEY}={','.join(f'{p:g}' for p in PITCHES)}"]
    resolution = [f"{RES_2D[0]}", f"{PITCH_KEY}={RES_2D[1]}"]
    maps = {}
    n_coarse = 25 * len(PITCHES)
    for follow in (REGIONS[:1], REGIONS):
        state, wall, spec, res = sweep(path, tmp / f"{name}-2d.h5", workers, OFFSETS, sets, resolution, follow)
        (m,) = region_maps(spec, state.rows, res)
        n, grid_n = len(state.rows), grid_equivalent(spec, res)
        maps[follow] = (m, n, wall)
        areas = ", ".join(f"{r} {m.areas[r][0]:.4g} [{m.areas[r][1]:.4g}, {m.areas[r][2]:.4g}]" for r in REGIONS)
        log(
            f"{name} 2-D at {res.text()}, boundaries of {', '.join(follow)}: {n} cases ({n_coarse} grid, "
            f"{n - n_coarse} refined) in {wall:.1f} s; a full grid at the resolution: {grid_n} cases "
            f"({n / grid_n:.1%}); areas [m rad]: {areas}; largest crossed cell {m.cell_size[0]:g} m x "
            f"{m.cell_size[1]:g} rad"
        )
    if not full:
        return
    nx = math.ceil(240 / RES_2D[0] - 1e-9) + 1
    ny = math.ceil(1.2 / RES_2D[1] - 1e-9) + 1
    xs = [round(-40 + RES_2D[0] * i, 9) for i in range(nx)]
    ys = [round(-0.6 + RES_2D[1] * j, 9) for j in range(ny)]
    t0 = time.perf_counter()
    rows = []
    if not sample:
        g, _w, _s, _r = sweep(
            path,
            tmp / f"{name}-2d-grid.h5",
            workers,
            f"-40:200:{RES_2D[0]}",
            [f"{PITCH_KEY}={','.join(f'{y:g}' for y in ys)}"],
        )
        rows = list(g.rows.values())
    else:  # one sweep per pitch value of the sample, each over its own offsets
        by_pitch: dict[float, list[float]] = {}
        for x, y in random.Random(0).sample([(x, y) for x in xs for y in ys], min(sample, nx * ny)):
            by_pitch.setdefault(y, []).append(x)
        for y, offs in sorted(by_pitch.items()):
            g, _w, _s, _r = sweep(path, tmp / f"{name}-2d-sample.h5", workers, sorted(offs), [f"{PITCH_KEY}={y:g}"])
            rows += list(g.rows.values())
    grid_wall = time.perf_counter() - t0
    scale = nx * ny / len(rows)
    truth = {(round(r.case.values[0], 9), round(r.case.values[1], 9)): _memberships([r]) for r in rows}
    box = 240 * 1.2
    areas = ", ".join(f"{r} {sum(t[r] for t in truth.values()) / len(truth) * box:.4g}" for r in REGIONS)
    what = (
        f"{len(rows)} of its points at random in {grid_wall:.1f} s, the whole grid scaled to {grid_wall * scale:.0f} s"
        if sample
        else f"the full grid: {len(rows)} cases in {grid_wall:.1f} s"
    )
    log(f"  {what}; its shares x the box [m rad]: {areas}")
    for follow, (m, n, wall) in maps.items():
        log(
            f"  boundaries of {', '.join(follow)}: {n / (nx * ny):.1%} of the cases, "
            f"{wall / (grid_wall * scale):.1%} of the wall time; against the grid: {_check_map(m, truth)}"
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scenarios", default="fig3,fig6")
    ap.add_argument("--only", choices=("1d", "2d", "both"), default="both")
    ap.add_argument("--no-full-2d", action="store_true", help="do not run the 2-D full grid")
    ap.add_argument("--sample", type=int, default=0, help="run N random points of the 2-D grid instead of all")
    args = ap.parse_args()
    for line in machine_lines():
        log(line)
    log(f"workers: {args.workers}")
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        sweep(SCENARIOS["fig3"], tmp / "warm.h5", args.workers, "0:0:1")  # the workers' kernels, once
        t0 = time.perf_counter()
        for name in args.scenarios.split(","):
            path = SCENARIOS[name]
            if args.only in ("1d", "both"):
                one_d(name, path, tmp, args.workers)
            if args.only in ("2d", "both"):
                two_d(name, path, tmp, args.workers, not args.no_full_2d, args.sample)
        log(f"benchmark wall time: {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
