"""The sweep's terminal tables at narrow widths (issue 33): a region of several intervals prints one
interval per line, never a literal ``\\x0a`` inside a cell, at 60 columns as at 80 and 200."""

from __future__ import annotations

import io

import pytest
import yaml

from auvsim.app import sweep as sw

SMALL = {
    "name": "small",
    "duration_s": 30,
    "dt_s": 0.2,
    "seed": 1,
    "initial": {"offset_m": 5.0},
    "reference": {"altitude_m": 50.0},
    "seafloor": {"model": "flat"},
    "metrics": {"hold_s": 4, "settle_band_m": 1.0},
    "controller": {"model": "ltv", "horizon_steps": 10, "weights": {"mode": "constant"}},
}


@pytest.mark.parametrize("width", [60, 80, 200])
def test_a_region_of_two_intervals_prints_one_per_line_without_escapes(tmp_path, width):
    from rich.console import Console

    from auvsim.app.tables import roa_tables

    p = tmp_path / "small.yaml"
    p.write_text(yaml.safe_dump(SMALL, sort_keys=False), encoding="utf-8")
    spec = sw.load_sweep(p, "-40:40:10", [], None)
    rows = {}
    for c in sw.expand(spec):
        off = c.values[0]
        conv = off <= -20 or off >= 10  # two intervals: [-40, -20] and [10, 40]
        rows[c.key] = sw.Row(
            c,
            "converged" if conv else "not converged",
            {"settling_time_s": 10.0, "tv_beta_rad": 1.0, "backward_duration_s": 0.0},
            "",
            0.0,
        )
    state = sw.SweepState(spec, rows)
    con = Console(width=width, record=True, file=io.StringIO())
    for t in roa_tables(state):
        con.print(t)
    text = con.export_text()
    assert "\\x0a" not in text and "x0a" not in text
    lines = text.splitlines()
    # one interval per line (at 60 columns the first is cut to "[-40, -2…" by the column's width)
    assert any("[-40, -2" in ln for ln in lines) and any("[10, 40]" in ln for ln in lines)
    assert not any("[-40, -2" in ln and "[10, 40]" in ln for ln in lines)
