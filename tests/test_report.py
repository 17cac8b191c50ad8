"""End-to-end tests of ``auvsim report``: HTML and Markdown reports from run and sweep files.

Run files come from the session-cached ``paper_run`` fixture (shortened paper scenarios) and are
copied into each test's own folder before use (the report writes next to its first input). Sweep
files are made once per module through ``auvsim sweep`` in-process.
"""

from __future__ import annotations

import base64
import re
import shutil
import struct
import zlib
from html import unescape
from pathlib import Path

import h5py
import pytest
import yaml
from small_scenario import BASE

PNG_SIG = b"\x89PNG\r\n\x1a\n"
RUN_STEMS = ("fig3", "fig6")
RUN_DURATION = 8
SWEEP_ARGS = ["--offsets", "0:20:10", "--set", "controller.model=lti,ltv", "--workers", "1", "-q"]


# -- helpers -----------------------------------------------------------------------------------------
def png_size(data: bytes) -> tuple[int, int]:
    """Check that ``data`` is a PNG (signature, IHDR with a valid CRC, IEND at the end); return (w, h)."""
    assert data[:8] == PNG_SIG, "not a PNG signature"
    length, ctype = struct.unpack(">I4s", data[8:16])
    assert ctype == b"IHDR" and length == 13, "first chunk is not a 13-byte IHDR"
    body = data[16:29]
    (crc,) = struct.unpack(">I", data[29:33])
    assert zlib.crc32(b"IHDR" + body) & 0xFFFFFFFF == crc, "IHDR CRC mismatch"
    w, h, depth, colour = struct.unpack(">IIBB", body[:10])
    assert depth in (1, 2, 4, 8, 16) and colour in (0, 2, 3, 4, 6)
    assert data[-12:] == b"\x00\x00\x00\x00IEND\xaeB`\x82", "PNG does not end with IEND"
    assert b"IDAT" in data
    assert 100 <= w <= 4000 and 100 <= h <= 4000, f"implausible figure size {w}x{h}"
    return w, h


def html_figures(text: str) -> dict[str, bytes]:
    """Figure id -> decoded embedded PNG."""
    figs = {}
    for m in re.finditer(r"<figure id='([^']+)'>(.*?)</figure>", text, re.S):
        img = re.search(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", m.group(2))
        assert img, f"figure {m.group(1)} has no embedded PNG"
        assert m.group(1) not in figs, f"duplicate figure id {m.group(1)}"
        figs[m.group(1)] = base64.b64decode(img.group(1), validate=True)
    return figs


def html_tables(text: str) -> dict[str, tuple[list[str], list[list[str]]]]:
    """Caption -> (header cells, body rows), all unescaped."""
    out = {}
    for m in re.finditer(
        r"<table><caption>(.*?)</caption><thead>(.*?)</thead><tbody>(.*?)</tbody></table>", text, re.S
    ):
        header = [unescape(c) for c in re.findall(r"<th>(.*?)</th>", m.group(2), re.S)]
        rows = [
            [unescape(c) for c in re.findall(r"<td>(.*?)</td>", r, re.S)]
            for r in re.findall(r"<tr>(.*?)</tr>", m.group(3), re.S)
        ]
        out[unescape(m.group(1))] = (header, rows)
    return out


def summary_table(text: str):
    hits = [v for k, v in html_tables(text).items() if k.startswith("Summary")]
    assert len(hits) == 1, list(html_tables(text))
    return hits[0]


def assert_self_contained(text: str) -> None:
    refs = re.findall(r"""(?:src|href)\s*=\s*['"]?([^'"\s>]*)""", text, re.I)
    assert refs, "no src attribute at all"
    bad = [r for r in refs if re.match(r"(https?:)?//", r, re.I) or not (r.startswith("data:") or r.startswith("#"))]
    assert not bad, f"external references: {bad[:3]}"
    assert "http://" not in text and "https://" not in text
    assert not re.search(r"<(script|link)\b", text, re.I)


def flat(s: str) -> str:
    """Terminal text with the line breaks rich inserts removed (paths may be folded at 80 columns)."""
    return s.replace("\n", "")


def run_facts(h5: Path) -> tuple[str, str]:
    with h5py.File(h5, "r") as f:
        return str(f.attrs["scenario_name"]), str(f["summary"].attrs["verdict"])


def no_report_written(root: Path) -> list[Path]:
    return sorted(p for pat in ("report.html", "report.md", "*.png", ".*.tmp-*", "*-report") for p in root.rglob(pat))


# -- fixtures ----------------------------------------------------------------------------------------
@pytest.fixture
def runs(paper_run, tmp_path):
    """Two short paper runs (fig3: LTI 50 m, fig6: LTV state-dependent 50 m), copied into tmp_path/runs."""
    d = tmp_path / "runs"
    d.mkdir()
    out = []
    for stem in RUN_STEMS:
        _, h5, _ = paper_run(stem, RUN_DURATION)
        out.append(Path(shutil.copy(h5, d / f"{stem}.h5")))
    return out


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    """Sweeps of a flat-floor scenario (60 s, long enough to converge from 0..20 m), made once:
    ``plain`` (1 seed), ``seeds2`` (--seeds 2), ``summary`` (--summary-only)."""
    from typer.testing import CliRunner

    from auvsim.app.cli import app

    d = tmp_path_factory.mktemp("report-sweeps")
    scen = dict(BASE, name="flat-sweep", duration_s=60.0)
    sp = d / "flat.yaml"
    sp.write_text(yaml.safe_dump(scen, sort_keys=False), encoding="utf-8")
    out = {}
    for name, extra in (("plain", []), ("seeds2", ["--seeds", "2"]), ("summary", ["--summary-only"])):
        h5 = d / f"{name}.h5"
        res = CliRunner().invoke(app, ["sweep", str(sp), *SWEEP_ARGS, *extra, "-o", str(h5)])
        assert res.exit_code == 0, (res.stdout, res.stderr)
        assert h5.is_file()
        out[name] = h5
    return out


@pytest.fixture
def sweep_copy(sweeps, tmp_path):
    def _copy(name: str, dest: str | None = None) -> Path:
        return Path(shutil.copy(sweeps[name], tmp_path / (dest or f"{name}.h5")))

    return _copy


def sweep_rows(h5: Path) -> list[dict]:
    with h5py.File(h5, "r") as f:
        tab = f["cases"][:]
    return [
        {
            "model": r["controller.model"].decode(),
            "offset": float(r["initial.offset_m"]),
            "verdict": r["verdict"].decode(),
        }
        for r in tab
    ]


def expected_region(rows: list[dict], model: str) -> str:
    """The contiguous converged offsets from the smallest |offset| (the grid here is 0, 10, 20)."""
    by_off: dict[float, list[str]] = {}
    for r in rows:
        if r["model"] == model:
            by_off.setdefault(r["offset"], []).append(r["verdict"])
    offs = sorted(by_off, key=abs)
    ok = [o for o in offs if all(v == "converged" for v in by_off[o])]
    if not offs or offs[0] not in ok:
        return "none"
    hi = offs[0]
    for o in sorted(o for o in offs if o >= offs[0]):
        if o not in ok:
            break
        hi = o
    return f"[{offs[0]:g}, {hi:g}]"


# -- run files ---------------------------------------------------------------------------------------
def test_single_run_html(cli, runs):
    h5 = runs[0]
    name, verdict = run_facts(h5)
    res = cli("report", h5)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    target = h5.parent / "fig3-report" / "report.html"
    assert target.is_file()
    text = target.read_text(encoding="utf-8")
    figs = html_figures(text)
    assert set(figs) == {"fig3_three_panel", "transient", "pitch", "fig3_estimation"}
    assert "runs_overlay" not in figs  # a single run: nothing to overlay
    for png in figs.values():
        png_size(png)
    header, rows = summary_table(text)
    assert header == ["figure", name]
    vrow = [r for r in rows if r[0] == "verdict"]
    assert vrow == [["verdict", verdict]]
    assert_self_contained(text)
    # terminal: the summary table, the verdict and the report's path
    assert "verdict" in res.stdout and verdict in res.stdout and name in res.stdout
    assert str(target) in flat(res.stdout)
    assert "4 figures" in res.stdout
    assert not any(k.startswith("Run versus run") for k in html_tables(text))  # one run: nothing to compare


def test_several_runs_overlaid(cli, runs):
    facts = [run_facts(h) for h in runs]
    res = cli("report", *runs)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    target = runs[0].parent / "fig3-report" / "report.html"
    text = target.read_text(encoding="utf-8")
    figs = html_figures(text)
    expected = {
        "runs_overlay",
        "fig3_three_panel",
        "fig6_three_panel",
        "transient",
        "pitch",
        "fig3_estimation",
        "fig6_estimation",
    }
    assert set(figs) == expected
    sizes = {k: png_size(v) for k, v in figs.items()}
    assert sizes["runs_overlay"][1] > sizes["pitch"][1]  # the three-panel figure is taller than the pitch strip
    # every figure is its own image (not the same PNG repeated)
    assert len({v for v in figs.values()}) == len(figs)
    header, rows = summary_table(text)
    assert header == ["figure"] + [n for n, _ in facts]
    assert [r for r in rows if r[0] == "verdict"] == [["verdict"] + [v for _, v in facts]]
    assert_self_contained(text)
    out = res.stdout
    assert "verdict" in out
    for n, v in facts:
        assert n in out and v in out
    assert str(target) in flat(out)
    assert "7 figures" in out
    ((cap, (head, rows)),) = [(k, v) for k, v in html_tables(text).items() if k.startswith("Run versus run")]
    assert head == ["figure", facts[0][0], facts[1][0], f"difference to {facts[0][0]}"]
    vrow = [r for r in rows if r[0] == "verdict"][0]
    assert vrow[3] == ("same" if facts[0][1] == facts[1][1] else "differs")
    assert any(r[3].startswith(("+", "-")) and r[3] != "-" for r in rows)  # numeric differences with a sign


def test_markdown_from_runs(cli, runs, tmp_path):
    outdir = tmp_path / "md"
    res = cli("report", *runs, "--format", "md", "-o", outdir)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    md = (outdir / "report.md").read_text(encoding="utf-8")
    assert not (outdir / "report.html").exists()
    refs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    names = {Path(r).stem for r in refs}
    assert names == {
        "runs_overlay",
        "fig3_three_panel",
        "fig6_three_panel",
        "transient",
        "pitch",
        "fig3_estimation",
        "fig6_estimation",
    }
    assert all(r.endswith(".png") and "/" not in r for r in refs)
    for r in refs:
        png_size((outdir / r).read_bytes())
    assert sorted(p.name for p in outdir.glob("*.png")) == sorted(refs)
    assert "**Summary**" in md and "| rule |" in md  # one verdict rule per run, as a row
    facts = [run_facts(h) for h in runs]
    assert "| figure | " + " | ".join(n for n, _ in facts) + " |" in md
    assert "| verdict | " + " | ".join(v for _, v in facts) + " |" in md
    assert "http://" not in md and "https://" not in md
    assert str(outdir / "report.md") in flat(res.stdout)


def test_default_folder_is_next_to_the_first_file(cli, runs, tmp_path, monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b" / "c"
    a.mkdir()
    b.mkdir(parents=True)
    first = Path(shutil.move(runs[1], a / "first.h5"))  # fig6 first this time
    second = Path(shutil.move(runs[0], b / "second.h5"))
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    res = cli("report", first, second)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    assert (a / "first-report" / "report.html").is_file()
    assert not (b / "second-report").exists()
    assert list(elsewhere.iterdir()) == []
    figs = html_figures((a / "first-report" / "report.html").read_text(encoding="utf-8"))
    assert {"first_three_panel", "second_three_panel", "first_estimation", "second_estimation"} <= set(figs)


def test_output_option_creates_nested_folders(cli, runs, tmp_path):
    outdir = tmp_path / "x" / "y" / "z"
    res = cli("report", runs[0], "-o", outdir)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    assert (outdir / "report.html").is_file()
    assert not (runs[0].parent / "fig3-report").exists()
    assert str(outdir / "report.html") in flat(res.stdout)


def test_open_hands_the_report_to_the_browser(cli, runs, tmp_path, monkeypatch):
    import webbrowser

    seen = []
    monkeypatch.setattr(webbrowser, "open", lambda url, *a, **k: seen.append(url) or True)
    res = cli("report", runs[0], "-o", tmp_path / "o", "--open")
    assert res.exit_code == 0, (res.stdout, res.stderr)
    assert seen == [(tmp_path / "o" / "report.html").resolve().as_uri()]


# -- what a run file stores for its reader ------------------------------------------------------------
def read_runs(*paths: Path) -> list:
    """The report's reading of run files (:func:`auvsim.app.report.read.read_file`), without drawing."""
    from auvsim.app.report.read import read_file
    from auvsim.results.runfile import open_results

    runs: list = []
    for p in paths:
        with open_results(p) as f:
            read_file(p, f, runs, [])
    return runs


@pytest.fixture
def bounded_run(cli, minimal, write_scenario, tmp_path):
    """A fresh 4 s run file of a scenario with beta_max 0.3 rad and the reference 40 m above the floor."""
    minimal["controller"]["beta_max_rad"] = 0.3
    minimal["reference"]["altitude_m"] = 40.0
    h5 = tmp_path / "bounded.h5"
    res = cli("run", write_scenario(minimal, "bounded.yaml"), "-o", h5, "-q")
    assert res.exit_code == 0, res.stderr
    return h5


def test_run_file_stores_reference_altitude_and_rudder_bound(bounded_run):
    with h5py.File(bounded_run, "r") as f:
        assert f.attrs["beta_max_rad"] == 0.3 and f.attrs["reference_altitude_m"] == 40.0
        assert not {"beta_max_rad", "reference_altitude_m"} & set(f["summary"].attrs)
    (run,) = read_runs(bounded_run)
    assert run.beta_max_rad == 0.3 and run.ref_alt == 40.0


def test_report_takes_the_bound_and_reference_from_the_attributes(bounded_run, monkeypatch):
    # attributes that disagree with the scenario text (0.3, 40 m) and with the data: the attributes win
    with h5py.File(bounded_run, "a") as f:
        f.attrs["beta_max_rad"] = 0.25
        f.attrs["reference_altitude_m"] = 41.5
    (run,) = read_runs(bounded_run)
    assert run.beta_max_rad == 0.25 and run.ref_alt == 41.5
    # and the three-panel figure draws what was read: bound lines at +-0.25, the reference 41.5 m above the floor
    import matplotlib.axes
    import numpy as np

    from auvsim.app.report import figures

    hlines, lines = [], []
    real_axhline, real_plot = matplotlib.axes.Axes.axhline, matplotlib.axes.Axes.plot

    def axhline(ax, y=0, *a, **k):
        hlines.append(y)
        return real_axhline(ax, y, *a, **k)

    def plot(ax, *a, **k):
        lines.append((k.get("label"), a))
        return real_plot(ax, *a, **k)

    monkeypatch.setattr(matplotlib.axes.Axes, "axhline", axhline)
    monkeypatch.setattr(matplotlib.axes.Axes, "plot", plot)
    figures.fig_three_panel([run], {run.label: "#000000"}, "t", "t")
    assert sorted(hlines) == [-0.25, 0.0, 0.25]
    (ref,) = [a for label, a in lines if label == f"{run.label}: reference"]
    assert np.array_equal(ref[1], run.d["seafloor/height_m"] + 41.5)


def test_run_file_of_0_1_0_without_the_attributes_still_reports(cli, bounded_run, tmp_path):
    # auvsim 0.1.0 wrote neither attribute: the bound comes from the scenario text, the reference from the data
    with h5py.File(bounded_run, "a") as f:
        del f.attrs["beta_max_rad"]
        del f.attrs["reference_altitude_m"]
    (run,) = read_runs(bounded_run)
    assert run.beta_max_rad == 0.3
    assert run.ref_alt == pytest.approx(40.0, abs=1e-9)
    res = cli("report", bounded_run, "-o", tmp_path / "rep")
    assert res.exit_code == 0, res.stderr
    figs = html_figures((tmp_path / "rep" / "report.html").read_text(encoding="utf-8"))
    assert "bounded_three_panel" in figs
    png_size(figs["bounded_three_panel"])
    # and with no beta_max in the scenario text either, the scenario default 0.5 as before
    with h5py.File(bounded_run, "a") as f:
        text = f.attrs["scenario_yaml"]
        assert "  beta_max_rad: 0.3\n" in text
        f.attrs["scenario_yaml"] = text.replace("  beta_max_rad: 0.3\n", "")
    (run,) = read_runs(bounded_run)
    assert run.beta_max_rad == 0.5


# -- sweep files -------------------------------------------------------------------------------------
def check_sweep_html(text: str, stem: str, rows: list[dict], expected_figs: set[str]):
    figs = html_figures(text)
    assert set(figs) == {f"{stem}_{n}" for n in expected_figs}
    for png in figs.values():
        png_size(png)
    tabs = html_tables(text)
    assert "Region of attraction per configuration" in tabs
    header, body = tabs["Region of attraction per configuration"]
    # the same cells as the terminal table of `auvsim sweep` (auvsim.app.tables.roa_cells)
    assert header[0] == "model" and "region" in header and "conv." in header and "safe" in header
    assert sorted(r[0] for r in body) == ["lti", "ltv"]
    ri, ci = header.index("region"), header.index("conv.")
    for r in body:
        n = sum(x["model"] == r[0] for x in rows)
        conv = sum(x["model"] == r[0] and x["verdict"] == "converged" for x in rows)
        assert r[ri] == expected_region(rows, r[0])
        assert r[ci] == f"{conv}/{n}"
    assert_self_contained(text)


def test_sweep_html(cli, sweep_copy):
    h5 = sweep_copy("plain")
    rows = sweep_rows(h5)
    assert len(rows) == 6
    res = cli("report", h5)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    target = h5.parent / "plain-report" / "report.html"
    text = target.read_text(encoding="utf-8")
    check_sweep_html(text, "plain", rows, {"roa", "settling_tv", "solve_time"})
    assert "PARTIAL" not in text
    out = res.stdout
    assert "Region of attraction per configuration" in out
    assert "lti" in out and "ltv" in out
    for m in ("lti", "ltv"):
        assert expected_region(rows, m) in out
    assert "PARTIAL" not in out
    assert str(target) in flat(out)


def test_sweep_with_seeds_has_the_probability_figure(cli, sweep_copy):
    h5 = sweep_copy("seeds2")
    rows = sweep_rows(h5)
    assert len(rows) == 12
    res = cli("report", h5)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    text = (h5.parent / "seeds2-report" / "report.html").read_text(encoding="utf-8")
    check_sweep_html(text, "seeds2", rows, {"roa", "settling_tv", "probability", "solve_time"})


def test_summary_only_sweep(cli, sweep_copy, tmp_path):
    h5 = sweep_copy("summary")
    with h5py.File(h5, "r") as f:  # the fixture really is summary-only: no per-step data
        assert len(f["cases_data"]) == 0 and len(f["cases_summary"]) == len(f["cases"])
    rows = sweep_rows(h5)
    res = cli("report", h5)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    check_sweep_html(
        (h5.parent / "summary-report" / "report.html").read_text(encoding="utf-8"),
        "summary",
        rows,
        {"roa", "settling_tv", "solve_time"},
    )
    res = cli("report", h5, "--format", "md", "-o", tmp_path / "md")
    assert res.exit_code == 0, (res.stdout, res.stderr)
    md = (tmp_path / "md" / "report.md").read_text(encoding="utf-8")
    refs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert sorted(refs) == sorted(f"summary_{n}.png" for n in ("roa", "settling_tv", "solve_time"))
    for r in refs:
        png_size((tmp_path / "md" / r).read_bytes())
    assert "**Region of attraction per configuration**" in md


def test_sweep_markdown_with_seeds(cli, sweep_copy, tmp_path):
    h5 = sweep_copy("seeds2")
    res = cli("report", h5, "--format", "md", "-o", tmp_path / "md")
    assert res.exit_code == 0, (res.stdout, res.stderr)
    md = (tmp_path / "md" / "report.md").read_text(encoding="utf-8")
    refs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert "seeds2_probability.png" in refs
    for r in refs:
        png_size((tmp_path / "md" / r).read_bytes())


def test_runs_and_sweep_in_one_report(cli, runs, sweep_copy, tmp_path):
    h5 = sweep_copy("plain")
    res = cli("report", runs[0], h5, "-o", tmp_path / "both")
    assert res.exit_code == 0, (res.stdout, res.stderr)
    text = (tmp_path / "both" / "report.html").read_text(encoding="utf-8")
    figs = html_figures(text)
    assert {"fig3_three_panel", "pitch", "fig3_estimation", "plain_roa", "plain_solve_time"} <= set(figs)
    caps = list(html_tables(text))
    assert any(c.startswith("Summary") for c in caps) and "Region of attraction per configuration" in caps


def test_sweep_in_which_nothing_converges(cli, short_paper, tmp_path):
    """A short paper scenario: no case converges; the report still succeeds, with no stray warnings."""
    sp = short_paper("fig4", duration_s=6)
    h5 = tmp_path / "nc.h5"
    res = cli("sweep", sp, *SWEEP_ARGS, "-o", h5)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    rows = sweep_rows(h5)
    assert all(r["verdict"] != "converged" for r in rows)
    res = cli("report", h5)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    assert "Warning" not in res.stderr
    text = (tmp_path / "nc-report" / "report.html").read_text(encoding="utf-8")
    check_sweep_html(text, "nc", rows, {"roa", "settling_tv", "solve_time"})


def test_partial_sweep(cli, sweep_copy):
    h5 = sweep_copy("plain", "partial.h5")
    with h5py.File(h5, "a") as f:
        n = f["cases"].shape[0]
        grid = int(f.attrs["n_grid_cases"])
        assert n == grid == 6
        f.attrs["complete"] = False
        f["cases"].resize((n - 1,))
    rows = sweep_rows(h5)
    assert len(rows) == 5
    res = cli("report", h5)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    text = (h5.parent / "partial-report" / "report.html").read_text(encoding="utf-8")
    partial = re.findall(r"<p class='partial'>(.*?)</p>", text, re.S)
    assert len(partial) == 1 and "PARTIAL" in partial[0]
    assert "5 of 6 grid cases" in unescape(partial[0])
    # the table describes the 5 finished cases only
    check_sweep_html(text, "partial", rows, {"roa", "settling_tv", "solve_time"})
    out = flat(res.stdout)
    assert "PARTIAL" in out and "5 of 6 grid cases" in out
    assert "Region of attraction per configuration" in out


# -- errors ------------------------------------------------------------------------------------------
def _make_bad(kind: str, good: Path, d: Path) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    p = d / f"{kind}.h5"
    if kind == "missing":
        return p
    if kind == "text":
        p.write_text("time_s,altitude\n0,50\n", encoding="utf-8")
    elif kind == "foreign":
        import numpy as np

        with h5py.File(p, "w") as f:
            f["data"] = np.random.default_rng(0).random((20, 3))
    else:
        shutil.copy(good, p)
        if kind == "newer":
            with h5py.File(p, "a") as f:
                f.attrs["schema_version"] = 999
        elif kind == "truncated":
            size = p.stat().st_size
            with open(p, "r+b") as fh:
                fh.truncate(size // 2)
        elif kind == "no_state":
            with h5py.File(p, "a") as f:
                del f["plant/state"]
        elif kind == "bad_bound":
            with h5py.File(p, "a") as f:
                f.attrs["beta_max_rad"] = "wide"
    return p


BAD_FILES = {
    "missing": ["no such file"],
    "text": ["not an hdf5"],
    "foreign": ["not one written by auvsim"],
    "newer": ["999", "newer"],
    "truncated": ["truncated"],
    "no_state": ["plant/state"],
    "bad_bound": ["beta_max_rad", "finite number"],
}


def assert_clean_failure(res, *words):
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr)
    err = flat(res.stderr)
    assert "error" in err.lower()
    for w in words:
        assert w.lower() in err.lower(), (w, res.stderr)
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout
    assert res.exception is None or isinstance(res.exception, SystemExit)
    assert "report:" not in res.stdout


@pytest.mark.parametrize("kind", list(BAD_FILES))
def test_bad_results_file(cli, runs, tmp_path, kind):
    bad = _make_bad(kind, runs[1], tmp_path / "bad")
    before = no_report_written(tmp_path)
    res = cli("report", bad)
    assert_clean_failure(res, str(bad), *BAD_FILES[kind])
    assert no_report_written(tmp_path) == before == []


@pytest.mark.parametrize("kind", ["missing", "truncated", "no_state"])
def test_one_bad_file_among_good_ones_writes_nothing(cli, runs, tmp_path, kind):
    bad = _make_bad(kind, runs[1], tmp_path / "bad")
    res = cli("report", runs[0], bad, "-o", tmp_path / "out")
    assert_clean_failure(res, str(bad), *BAD_FILES[kind])
    assert not (tmp_path / "out").exists()
    assert no_report_written(tmp_path) == []


def test_unknown_format(cli, runs, tmp_path):
    res = cli("report", runs[0], "--format", "pdf")
    assert_clean_failure(res, "--format", "pdf")
    assert no_report_written(tmp_path) == []


def test_output_is_an_existing_file(cli, runs, tmp_path):
    target = tmp_path / "taken"
    target.write_text("keep me\n", encoding="utf-8")
    res = cli("report", runs[0], "-o", target)
    assert_clean_failure(res, str(target), "not a directory")
    assert target.read_text(encoding="utf-8") == "keep me\n"
    assert no_report_written(tmp_path) == []


def test_size_sweep_gets_the_oscillation_and_settling_against_size_figure(tmp_path):
    """A sweep with a vehicle.length_scale axis (the base scenario names the vehicle as a string)
    reports oscillation and settling time against the size; a sweep without one does not."""
    import yaml as _yaml
    from typer.testing import CliRunner

    from auvsim.app.cli import app

    scen = tmp_path / "s.yaml"
    scen.write_text(
        _yaml.safe_dump(
            {
                "name": "size",
                "duration_s": 6,
                "vehicle": "default",
                "seafloor": {"model": "flat"},
                "initial": {"offset_m": 5.0},
                "estimator": {"kind": "truth"},
                "controller": {"model": "ltv", "horizon_steps": 10, "weights": {"mode": "state_dependent"}},
            }
        )
    )
    out = tmp_path / "size.h5"
    r = CliRunner().invoke(
        app,
        [
            "sweep",
            str(scen),
            "--offsets",
            "5:10:5",
            "--set",
            "vehicle.length_scale=1,2",
            "--workers",
            "1",
            "-q",
            "-o",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(app, ["report", str(out), "-o", str(tmp_path / "rep"), "--format", "md"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "rep" / "size_size.png").stat().st_size > 1000
    assert "against vehicle size" in (tmp_path / "rep" / "report.md").read_text()
    with __import__("h5py").File(out) as f:
        assert sorted(set(f["cases"]["vehicle.length_scale"])) == [1.0, 2.0]


@pytest.mark.parametrize("fmt", ["html", "md"])
def test_text_that_is_not_utf8_is_shown_escaped(cli, runs, fmt):
    """A string attribute holding bytes that are not UTF-8 (h5py reads them as lone surrogates):
    the report is written with the bytes as visible escapes, not an internal error (found by
    test_fuzz: one flipped byte of a run file gave exit 1, UnicodeEncodeError)."""
    h5 = runs[0]
    with h5py.File(h5, "r+") as f:
        g = f["summary"]
        g.attrs.create("verdict", data=b"conv\x80erged", dtype=h5py.string_dtype("utf-8"))
    res = cli("report", h5, "--format", fmt)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    target = h5.parent / "fig3-report" / f"report.{fmt}"
    shown = "conv\\udc80erged" if fmt == "html" else "conv\\\\udc80erged"  # Markdown escapes the backslash
    assert shown in target.read_text(encoding="utf-8")


def test_a_damaged_axis_value_in_a_sweep_table_names_the_file(cli, tmp_path):
    """A text axis value of the cases table with a NUL byte (a bit flip the fuzzer found): the
    report names the file, the column and the row, exit 2 (it said "--set: invalid YAML")."""
    sc = yaml.safe_load((Path(__file__).resolve().parents[1] / "scenarios/paper/fig2_lti_const_20m.yaml").read_text())
    sc["duration_s"] = 2
    sp = tmp_path / "s.yaml"
    sp.write_text(yaml.safe_dump(sc))
    out = tmp_path / "sw.h5"
    res = cli(
        "sweep", sp, "--offsets", "0:10:10", "--set", "controller.model=lti,ltv", "--workers", "1", "-o", out, "-q"
    )
    assert res.exit_code == 0, res.stderr
    with h5py.File(out, "r+") as f:
        t = f["cases"][:]
        col = t["controller.model"].copy()
        col[0] = b"l\x00i"
        t["controller.model"] = col
        f["cases"][...] = t
    res = cli("report", out, "-o", tmp_path / "rep")
    assert res.exit_code == 2
    assert f"{out}: a sweep file with missing or damaged parts (cases table: column 'controller.model'" in res.stderr
    assert "Traceback" not in res.stderr


def test_the_region_map_labels_marks_and_legends(cli, tmp_path, monkeypatch):
    """Issue 23, item 6: rows labelled only by the axes that vary (no 'duration_s=60'); no
    'refined case' legend without --refine; an edge at the grid's end with no failure beyond it is
    marked (the region may go on); the settling/TV legend sits outside the axes."""
    from auvsim.app.report import figures as F
    from auvsim.app.report.sweep_figures import sweep_figures
    from auvsim.app.sweep import load_sweep_state

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "s.h5"
    res = cli(
        "sweep",
        root / "scenarios" / "paper" / "fig5_ltv_const_50m.yaml",
        "--offsets",
        "0:20:20",
        "--set",
        "duration_s=40",
        "--set",
        "controller.model=lti,ltv",
        "--summary-only",
        "-q",
        "-o",
        out,
    )
    assert res.exit_code == 0, res.stderr
    drawn = []
    monkeypatch.setattr(F, "_png", lambda fig, tight=True: drawn.append(fig) or b"")
    with h5py.File(out) as f:
        state, facts = load_sweep_state(f, str(out))
        sweep_figures(state, f, "s", facts)  # renders through figures._png
    roa, settle = drawn[0], drawn[1]
    labels = [t.get_text() for t in roa.axes[0].get_yticklabels()]
    assert labels == ["model=lti", "model=ltv"], labels
    legend = [t.get_text() for lg in roa.legends for t in lg.get_texts()]
    assert "refined case" not in legend and "region goes on past the grid" in legend
    assert settle.legends and not settle.axes[0].get_legend()  # the figure's legend, not one on the data
