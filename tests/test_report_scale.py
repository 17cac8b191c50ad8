"""The report's size is bounded (issue 12, family 9): a 20,000-case summary-only sweep is
reported from its ``cases`` table without opening a per-case group; sizes are checked before
anything is read, and a crafted file beyond a bound is refused in one line (exit 2).

No timing here (see benchmarks/report_scale.py): the tests count what is read and drawn.
Sweep files are written directly in the layout of :class:`auvsim.app.sweep.SweepFile` (the
driver's journal round trip per case would take minutes for 20,000 cases); their case
groups are hard links to one real case group, so that each name opens a group as in a
file of the driver.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from unittest import mock

import h5py
import numpy as np
import pytest
import yaml
from small_scenario import BASE

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = dict(BASE, name="scale")


def _summary(offset: float) -> dict:
    from auvsim.app.sweep import ROW_FIGURES

    s = {f: 1.0 for f in ROW_FIGURES}
    s.update(verdict="converged" if abs(offset) < 30 else "diverged", headed_backward="no", qp_failures=0)
    return s


def build_sweep(path: Path, n_cfg: int, n_off: int, seeds: int = 1, summary_only: bool = True) -> Path:
    """A complete sweep file of ``n_off`` offsets x ``n_cfg`` cruise speeds x ``seeds``, as the
    driver writes it (same attributes, table and groups), with synthetic summaries."""
    from auvsim import __version__
    from auvsim.app.sweep import OFFSET_KEY, SweepFile, expand, load_sweep, make_row, row_dtype
    from auvsim.app.sweep.journal import _fill_case
    from auvsim.results.runfile import SCHEMA_VERSION

    sp = path.with_suffix(".yaml")
    sp.write_text(yaml.safe_dump(SCENARIO), encoding="utf-8")
    vals = ",".join(str(1.0 + i / 100) for i in range(n_cfg))
    spec = load_sweep(sp, f"-40:{-40 + 0.4 * (n_off - 1):g}:0.4", [f"cruise_speed_mps={vals}"], seeds)
    cases = expand(spec)
    dtype = row_dtype(spec, spec.axes)
    i_off = list(spec.axes).index(OFFSET_KEY)
    results = [{"key": c.key, "summary": _summary(c.values[i_off]), "error": "", "wall_time_s": 0.0} for c in cases]
    rows = np.concatenate([make_row(dtype, spec, c, r) for c, r in zip(cases, results)])
    attrs = {
        "auvsim_version": __version__,
        "schema_version": SCHEMA_VERSION,
        "scenario_yaml": spec.text,
        "scenario_name": "scale",
        "sweep_spec": spec.to_json(),
        "seed": 1,
        "seeds": json.dumps(sorted({c.seed for c in cases})),
        "n_grid_cases": len(cases),
        "summary_only": summary_only,
        "refine": False,
        "created": "2026-01-01T00:00:00+00:00",
        "piqp_version": "0",
    }
    sf = SweepFile(path, spec, summary_only, attrs, dtype)
    sf.create()
    f = sf.f
    f["cases"].resize((len(cases),))
    f["cases"][:] = rows
    first = f["cases_data"].create_group(cases[0].key)
    _fill_case(first, rows[:1], results[0])  # the group a case's journal file holds
    for c in cases[1:]:
        f["cases_data"][c.key] = first  # a hard link: opens a real case group
    sf.close(True)
    return path


@pytest.fixture(scope="module")
def big(tmp_path_factory) -> Path:
    """20,000 summary-only cases: 200 offsets x 100 cruise speeds (as benchmarks/report_scale.py)."""
    return build_sweep(tmp_path_factory.mktemp("scale") / "big.h5", 100, 200)


@pytest.fixture
def cli():
    from typer.testing import CliRunner

    from auvsim.app.cli import app

    def run(*args):
        return CliRunner().invoke(app, [str(a) for a in args])

    return run


def exit2(res, *words):
    """One clean line on stderr, exit 2, no traceback, naming ``words``."""
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr)
    err = " ".join(res.stderr.split())
    for w in words:
        assert w in err, (w, res.stderr)
    assert "Traceback" not in res.stderr + res.stdout


def _opens_under_cases_data():
    """Patch h5py's object opening; the returned list collects every path opened below cases_data."""
    opened: list[str] = []
    real = h5py.h5o.open

    def counting(loc, name, *a, **k):
        obj = real(loc, name, *a, **k)
        full = h5py.h5i.get_name(obj) or b""
        if full.startswith(b"/cases_data/"):
            opened.append(full.decode())
        return obj

    return opened, mock.patch.object(h5py.h5o, "open", counting)


def test_20000_case_summary_only_sweep_reports_from_the_table_alone(big, tmp_path):
    import matplotlib.axes

    from auvsim.app.report import write_report

    with h5py.File(big, "r") as f:
        assert f["cases"].shape == (20_000,) and len(f["cases_data"]) == 20_000
    opened, patch = _opens_under_cases_data()
    calls = {"scatter": 0}
    real_scatter = matplotlib.axes.Axes.scatter

    def scatter(self, *a, **k):
        calls["scatter"] += 1
        return real_scatter(self, *a, **k)

    with patch, mock.patch.object(matplotlib.axes.Axes, "scatter", scatter):
        target, sections = write_report([big], tmp_path / "rep", "md")
    assert opened == []  # not one per-case group was opened
    # one scatter per (verdict, refined) group (2 verdicts here); no legend diamond: nothing was refined
    assert calls["scatter"] == 2
    sec = sections[0]
    assert [fg.name for fg in sec.figures] == ["big_roa", "big_settling_tv", "big_solve_time"]
    roa = sec.tables[0]
    assert len(roa[2]) == 100  # the table lists every configuration
    for fg in sec.figures:
        assert "Only the first 20 of 100 configurations are drawn" in fg.caption
    text = target.read_text(encoding="utf-8")
    assert "Only the first 20 of 100 configurations" in text


def test_summary_only_solve_times_come_from_the_table(tmp_path):
    """The per-case medians of the table are the box plot's data: the same values the case
    groups hold."""
    from auvsim.app.report.read import read_file
    from auvsim.results.runfile import open_results, probe_hdf5

    p = build_sweep(tmp_path / "small.h5", 2, 5)
    assert probe_hdf5(p) == "table"
    sweeps: list = []
    with open_results(p, deep_links=False) as f:
        read_file(p, f, [], sweeps, "table")
        _, _, state, facts = sweeps[0]
        assert facts["read_groups"] is False and facts["summary_only"] is True
        first = next(iter(f["cases_data"].values()))
        assert first["summary"].attrs["solve_time_median_ms"] == 1.0
        assert {r.summary["solve_time_median_ms"] for r in state.rows.values()} == {1.0}


def test_probe_modes(tmp_path):
    """Summary-only or more than DEEP_CASES case groups: the table alone; another sweep: the
    table and each case's solve times and summary; anything else: the whole file."""
    from auvsim.results import probe

    full = build_sweep(tmp_path / "full.h5", 2, 3, summary_only=False)
    assert probe.probe_hdf5(full) == "cases"
    with mock.patch.object(probe, "DEEP_CASES", 5):
        assert probe.probe_hdf5(full) == "table"  # 6 case groups: more than 5
    assert probe.probe_hdf5(build_sweep(tmp_path / "so.h5", 2, 3)) == "table"
    with h5py.File(full, "a") as f:
        f.attrs["kind"] = "run"
    assert probe.probe_hdf5(full) == "full"


def test_probe_is_bounded_by_cpu_time_not_the_wall_clock(tmp_path):
    """A probe that never finishes its read (here: the real probe script made to spin after its
    imports) is ended by its own RLIMIT_CPU and the file refused as one whose reading does not
    finish; the wall clock plays no part, so a loaded machine cannot make a good file look
    damaged (it had a 60 s wall-clock timeout)."""
    from auvsim.core.errors import ResultsError
    from auvsim.results import probe

    full = build_sweep(tmp_path / "full.h5", 2, 3, summary_only=False)
    assert probe.probe_hdf5(full, cpu_s=1) == "cases"  # a good file needs well under a second of CPU
    with (
        mock.patch.object(probe, "_PROBE", probe._PROBE.replace("import h5py\n", "import h5py\nwhile True: pass\n", 1)),
        pytest.raises(ResultsError, match="reading it does not finish"),
    ):
        probe.probe_hdf5(full, cpu_s=1)


def test_per_step_solve_times_of_a_small_full_sweep_are_read(tmp_path):
    """A sweep with per-step solve times and at most DEEP_CASES cases: the box plot draws them."""
    from auvsim.app.report import write_report

    p = build_sweep(tmp_path / "full.h5", 2, 3, summary_only=False)
    with h5py.File(p, "a") as f:
        first = next(iter(f["cases_data"].values()))  # every case group is this one (hard links)
        first["solver/solve_time_s"] = np.full(20, 2e-3)
    opened, patch = _opens_under_cases_data()
    with patch:
        _, sections = write_report([p], tmp_path / "rep", "md")
    assert len({o.split("/")[2] for o in opened if o.count("/") == 2}) >= 1
    assert (tmp_path / "rep" / "full_solve_time.png").is_file()


def test_per_step_solve_times_are_bounded_in_all(cli, tmp_path):
    """Each case's per-step solve times within the bound, but more than it over all cases: refused."""
    from auvsim.results import probe

    p = build_sweep(tmp_path / "full.h5", 2, 3, summary_only=False)
    with h5py.File(p, "a") as f:
        first = next(iter(f["cases_data"].values()))
        first["solver/solve_time_s"] = np.full(1000, 2e-3)  # 8,000 bytes, in each of the 6 cases
    with mock.patch.object(probe, "MAX_DATASET_BYTES", 10_000):
        exit2(cli("report", p, "-o", tmp_path / "rep"), str(p), "per-step solve times of more than 10000 bytes")


def test_external_link_on_the_read_path_of_a_case_is_refused(cli, tmp_path):
    p = build_sweep(tmp_path / "full.h5", 2, 3, summary_only=False)
    os.mkfifo(tmp_path / "fifo.h5")
    with h5py.File(p, "a") as f:
        first = next(iter(f["cases_data"].values()))
        first["solver"] = h5py.ExternalLink(str(tmp_path / "fifo.h5"), "/x")
    exit2(cli("report", p, "-o", tmp_path / "rep"), str(p), "external link", "/solver")


def test_whole_file_probe_is_bounded_by_object_count(cli, tmp_path):
    from auvsim.results import probe

    p = build_sweep(tmp_path / "other.h5", 2, 3)
    with h5py.File(p, "a") as f:
        f.attrs["kind"] = "run"  # not a sweep: visited whole
    with mock.patch.object(probe, "MAX_OBJECTS", 5):
        exit2(cli("report", p, "-o", tmp_path / "rep"), str(p), "too large to report", "more than 5 objects")
    assert not (tmp_path / "rep").exists()


def test_dataset_size_is_checked_before_reading(cli, tmp_path):
    from auvsim.results import probe

    p = build_sweep(tmp_path / "so.h5", 2, 3)
    with mock.patch.object(probe, "MAX_DATASET_BYTES", 1000):
        exit2(cli("report", p, "-o", tmp_path / "rep"), str(p), "too large to report", "dataset cases of shape (6,)")


def test_cases_table_rows_are_bounded(cli, tmp_path):
    from auvsim.app.report import bounds

    p = build_sweep(tmp_path / "so.h5", 2, 3)
    with mock.patch.object(bounds, "MAX_REPORT_CASES", 5):
        exit2(cli("report", p, "-o", tmp_path / "rep"), str(p), "6 cases in its table (at most 5)")


def _craft_axes(p: Path, axes: dict, seeds: int = 1) -> None:
    with h5py.File(p, "a") as f:
        f.attrs["sweep_spec"] = json.dumps({"axes": axes, "seeds": seeds})


def test_crafted_3000_by_3000_spec_is_refused_without_hanging(tmp_path):
    """A file whose stored spec claims 3000 x 3000 values (9,000,000 configurations) for its few
    rows: refused before any configuration is enumerated, in one line (subprocess: a hang
    would end in the guard's timeout, not stall the suite)."""
    p = build_sweep(tmp_path / "crafted.h5", 2, 3)
    _craft_axes(
        p,
        {
            "initial.offset_m": [float(i) for i in range(3000)],
            "cruise_speed_mps": [1.0 + i / 1000 for i in range(3000)],
        },
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run(
        [sys.executable, "-m", "auvsim", "report", str(p), "-o", str(tmp_path / "rep")],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 2, (res.stdout, res.stderr)
    err = " ".join(res.stderr.split())
    assert str(p) in err and "too large to report" in err and "9000000 cases" in err
    assert "3000 (initial.offset_m) x 3000 (cruise_speed_mps)" in err
    assert "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "rep").exists()


def test_crafted_seeds_are_refused(cli, tmp_path):
    p = build_sweep(tmp_path / "crafted.h5", 2, 3)
    _craft_axes(p, {"initial.offset_m": [0.0], "cruise_speed_mps": [1.0]}, seeds=10**12)
    exit2(cli("report", p, "-o", tmp_path / "rep"), str(p), "seeds per case")


def test_oversized_spec_text_is_refused_before_it_is_parsed(cli, tmp_path):
    from auvsim.app.report import bounds

    p = build_sweep(tmp_path / "crafted.h5", 2, 3)
    with h5py.File(p, "a") as f:
        f.attrs["scenario_yaml"] = "a: [" * 5000  # a variable-length string: its size is not stored
    with mock.patch.object(bounds, "MAX_SPEC_BYTES", 10_000):
        exit2(cli("report", p, "-o", tmp_path / "rep"), str(p), "attribute scenario_yaml of 20000 bytes")


def test_many_offsets_with_seeds_summarise_the_probability_table(cli, tmp_path):
    """More offsets than MAX_PROBABILITY_COLUMNS: no probability table (a note says so), the
    figure is still drawn."""
    from auvsim.app.report.bounds import MAX_PROBABILITY_COLUMNS

    p = build_sweep(tmp_path / "seeds.h5", 1, MAX_PROBABILITY_COLUMNS + 1, seeds=2)
    res = cli("report", p, "-o", tmp_path / "rep", "--format", "md")
    assert res.exit_code == 0, (res.stdout, res.stderr)
    text = (tmp_path / "rep" / "report.md").read_text(encoding="utf-8")
    assert "Convergence probability per initial offset" not in text
    assert f"not tabulated: more than {MAX_PROBABILITY_COLUMNS} offsets" in text
    assert (tmp_path / "rep" / "seeds_probability.png").is_file()


def test_external_link_at_the_root_of_a_table_read_sweep_is_refused(cli, tmp_path):
    p = build_sweep(tmp_path / "so.h5", 2, 3)
    os.mkfifo(tmp_path / "fifo.h5")
    with h5py.File(p, "a") as f:
        f["elsewhere"] = h5py.ExternalLink(str(tmp_path / "fifo.h5"), "/x")
    exit2(cli("report", p, "-o", tmp_path / "rep"), str(p), "external link", "elsewhere")


def test_roa_rows_are_grouped_in_one_pass(big):
    """roa_table_rows visits each case a bounded number of times, not once per configuration."""
    from auvsim.app.sweep import load_sweep_state, roa, roa_table_rows
    from auvsim.results.runfile import open_results

    with open_results(big, deep_links=False) as f:
        state, _ = load_sweep_state(f, str(big))
    calls = {"n": 0}
    real = roa.config_of

    def counting(spec, case):
        calls["n"] += 1
        return real(spec, case)

    with mock.patch.object(roa, "config_of", counting):
        rows = roa_table_rows(state)
    assert len(rows) == 100
    assert calls["n"] <= 5 * len(state.rows)  # was about 11 x 100 x 20,000
