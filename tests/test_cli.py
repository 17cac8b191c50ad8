"""The ``auvsim`` command, end to end: in-process with ``typer.testing.CliRunner`` and as a real process."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

import auvsim

PAPER = sorted((Path(__file__).resolve().parents[1] / "scenarios" / "paper").glob("*.yaml"))
VERDICTS = {"converged", "converged, oscillating", "not converged", "diverged", "collision", "stalled", "unreliable"}


def table_verdict(stdout: str) -> str:
    """The value in the 'verdict' row of the summary table."""
    m = re.search(r"^\W*verdict\W+(.+?)\s*\W*$", stdout, re.M)
    assert m, f"no verdict row in:\n{stdout}"
    return m.group(1)


def file_verdict(h5) -> str:
    with h5py.File(h5, "r") as f:
        v = f["summary"].attrs["verdict"]
    return v.decode() if isinstance(v, bytes) else v


def no_traceback(res):
    assert "Traceback" not in (res.stdout or "") + (res.stderr or "")


# -- every paper scenario, shortened ----------------------------------------------------------


@pytest.mark.parametrize("path", PAPER, ids=lambda p: p.stem)
def test_paper_scenario_runs(path, short_paper, cli, tmp_path):
    sp = short_paper(path, duration_s=5)
    out = tmp_path / "out.h5"
    res = cli("run", sp, "-o", out, "-q")
    assert res.exit_code == 0, res.stderr
    no_traceback(res)
    assert out.is_file()
    verdict = table_verdict(res.stdout)
    assert verdict in VERDICTS
    assert verdict == file_verdict(out)
    for label in ("settling time", "total variation of beta", "QP failures", "max |beta|"):
        assert label in res.stdout
    with h5py.File(out, "r") as f:
        assert f["time_s"].shape[0] <= 25
        assert f.attrs["scenario_yaml"] == sp.read_text(encoding="utf-8")


def test_several_scenarios_in_one_run_the_large_paper_set(short_paper, cli, tmp_path, monkeypatch):
    """``auvsim run scenarios/paper-large/*.yaml``: each file in turn to results/<name>.h5, at size x4."""
    large = sorted((Path(__file__).resolve().parents[1] / "scenarios" / "paper-large").glob("*.yaml"))
    assert len(large) == 6
    files = [short_paper(p, duration_s=2, dest=p.name) for p in large]
    monkeypatch.chdir(tmp_path)
    res = cli("run", *files, "-q")
    assert res.exit_code == 0, res.stderr
    for p in large:
        h5 = tmp_path / "results" / f"{p.stem.replace('_', '-')}-large.h5"
        assert h5.is_file(), h5
        with h5py.File(h5) as f:
            assert f.attrs["vehicle_length_scale"] == 4.0
            assert json.loads(f.attrs["vehicle_params_json"])["mass_kg"] == pytest.approx(30.48 * 4**3)
    res = cli("run", *files[:2], "-o", tmp_path / "x.h5", "-q")
    assert res.exit_code == 2 and "--output" in res.stderr and not (tmp_path / "x.h5").exists()


def test_progress_bar_mode_runs(short_paper, cli, tmp_path):
    # without -q the progress bar goes to stderr; the table still goes to stdout
    res = cli("run", short_paper("fig4", duration_s=4), "-o", tmp_path / "p.h5")
    assert res.exit_code == 0, res.stderr
    no_traceback(res)
    assert table_verdict(res.stdout) in VERDICTS
    assert "verdict" not in res.stderr


def test_version(cli):
    res = cli("--version")
    assert res.exit_code == 0
    assert res.stdout.strip() == f"auvsim {auvsim.__version__}"


def test_version_matches_package_metadata():
    from importlib.metadata import version

    assert version("auvsim") == auvsim.__version__


def test_run_help(cli):
    res = cli("run", "--help")
    assert res.exit_code == 0
    for opt in ("--output", "--force", "--quiet"):
        assert opt in res.stdout


# -- bad input: exit 2, file and key named, no traceback ------------------------------------------


BAD = [
    ("dt_s: -0.2\n", "dt_s"),
    ("horizon_steps: 0\n", "controller.horizon_steps"),
    ("beta_max_rad: 2.0\n", "controller.beta_max_rad"),
    ("dt_s: .nan\n", "dt_s"),
    ("duration_s: .inf\n", "duration_s"),
    ("weights: {mode: constant, foo: 1}\n", "controller.weights.foo"),
    ("colour: red\n", "colour"),
    ("model: mpc\n", "controller.model"),
]


def _bad_scenario(tmp_path, minimal, fragment: str) -> Path:
    import yaml

    frag = yaml.safe_load(fragment)
    ((k, v),) = frag.items()
    if k in ("horizon_steps", "beta_max_rad", "weights", "model"):
        minimal["controller"][k] = v
    else:
        minimal[k] = v
    text = yaml.safe_dump(minimal, sort_keys=False)
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("fragment, key", BAD, ids=[k for _, k in BAD])
def test_bad_scenario_exits_2(cli, tmp_path, minimal, fragment, key):
    p = _bad_scenario(tmp_path, minimal, fragment)
    out = tmp_path / "out.h5"
    res = cli("run", p, "-o", out, "-q")
    assert res.exit_code == 2, (res.stdout, res.stderr)
    no_traceback(res)
    assert f"{p}: {key}:" in res.stderr
    assert "error" in res.stderr
    assert not out.exists()
    assert res.stdout == ""


def test_several_problems_all_printed(cli, write_scenario, minimal, tmp_path):
    minimal["dt_s"] = -1
    minimal["controller"]["horizon_steps"] = 0
    del minimal["name"]
    p = write_scenario(minimal)
    res = cli("run", p, "-o", tmp_path / "o.h5")
    assert res.exit_code == 2
    for key in ("dt_s", "controller.horizon_steps", "name"):
        assert f"{p}: {key}:" in res.stderr
    assert res.stderr.count("error:") == 3


@pytest.mark.parametrize(
    "text, words",
    [
        (None, "no such file"),
        ("", "empty"),
        ("- a\n- b\n", "mapping"),
        ("name: x\ndt_s: 0.2\nseed: a: b\n", "line 3, column 8"),
        ("!!python/object/apply:os.system ['touch {marker}']\n", "invalid YAML"),
    ],
    ids=["missing", "empty", "list", "yaml-syntax", "python-tag"],
)
def test_unreadable_scenario_exits_2(cli, tmp_path, text, words):
    p = tmp_path / "s.yaml"
    marker = tmp_path / "EXECUTED"
    if text is not None:
        p.write_text(text.format(marker=marker))
    res = cli("run", p, "-o", tmp_path / "o.h5")
    assert res.exit_code == 2
    no_traceback(res)
    assert str(p) in res.stderr and words in res.stderr
    assert not marker.exists()
    assert not (tmp_path / "o.h5").exists()


def test_missing_vehicle_file_exits_2(cli, write_scenario, minimal, tmp_path):
    minimal["vehicle"] = "no_such_vehicle.yaml"
    p = write_scenario(minimal)
    res = cli("run", p, "-o", tmp_path / "o.h5")
    assert res.exit_code == 2
    no_traceback(res)
    assert f"{p}: vehicle:" in res.stderr and "no_such_vehicle.yaml" in res.stderr


def test_missing_profile_csv_exits_2(cli, write_scenario, minimal, tmp_path):
    minimal["seafloor"] = {"model": "profile", "csv": "floor.csv"}
    p = write_scenario(minimal)
    res = cli("run", p, "-o", tmp_path / "o.h5")
    assert res.exit_code == 2
    no_traceback(res)
    assert f"{p}: seafloor.csv:" in res.stderr


def test_profile_csv_relative_to_the_scenario(cli, write_scenario, minimal, tmp_path):
    (tmp_path / "floor.csv").write_text("distance_m,height_m\n0,0\n100,1\n200,0\n300,-1\n400,0\n")
    minimal["seafloor"] = {"model": "profile", "csv": "floor.csv"}
    p = write_scenario(minimal)
    out = tmp_path / "o.h5"
    res = cli("run", p, "-o", out, "-q")  # run from another directory: the csv is found beside the scenario
    assert res.exit_code == 0, res.stderr
    with h5py.File(out, "r") as f:
        assert f["seafloor/height_m"][0] == pytest.approx(0.0, abs=1e-9)


# -- output path handling -------------------------------------------------------------------------


def test_existing_output_without_force_is_refused(cli, short_paper, tmp_path):
    out = tmp_path / "exists.h5"
    out.write_bytes(b"precious")
    before = out.stat().st_mtime_ns
    res = cli("run", short_paper("fig2", duration_s=2), "-o", out, "-q")
    assert res.exit_code == 2
    no_traceback(res)
    assert str(out) in res.stderr and "--force" in res.stderr
    assert out.read_bytes() == b"precious"
    assert out.stat().st_mtime_ns == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_force_overwrites(cli, short_paper, tmp_path):
    out = tmp_path / "exists.h5"
    out.write_bytes(b"precious")
    res = cli("run", short_paper("fig2", duration_s=2), "-o", out, "--force", "-q")
    assert res.exit_code == 0, res.stderr
    assert h5py.is_hdf5(out)
    assert file_verdict(out) in VERDICTS


def test_force_overwrites_a_previous_run(cli, short_paper, tmp_path):
    out = tmp_path / "r.h5"
    assert cli("run", short_paper("fig2", duration_s=2, dest="a.yaml"), "-o", out, "-q").exit_code == 0
    assert cli("run", short_paper("fig2", duration_s=3, dest="b.yaml"), "-o", out, "-q").exit_code != 0
    with h5py.File(out, "r") as f:
        assert f["time_s"].shape[0] == 10  # the refused second run did not touch it
    assert cli("run", short_paper("fig2", duration_s=3, dest="b.yaml"), "-o", out, "--force", "-q").exit_code == 0
    with h5py.File(out, "r") as f:
        assert f["time_s"].shape[0] == 15


def test_default_output_is_results_name_h5_in_cwd(cli, short_paper, tmp_path, monkeypatch):
    sp = short_paper("fig2", duration_s=2)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    res = cli("run", sp, "-q")
    assert res.exit_code == 0, res.stderr
    expected = work / "results" / "fig2-lti-const-20m.h5"
    assert expected.is_file()
    assert [p.name for p in (work / "results").iterdir()] == [expected.name]
    assert not (sp.parent / "results").exists()
    # and the default output is also protected without --force
    res = cli("run", sp, "-q")
    assert res.exit_code == 2 and "--force" in res.stderr


def test_missing_output_directories_are_created(cli, short_paper, tmp_path):
    out = tmp_path / "a" / "b" / "c" / "run.h5"
    res = cli("run", short_paper("fig2", duration_s=2), "-o", out, "-q")
    assert res.exit_code == 0, res.stderr
    assert out.is_file() and h5py.is_hdf5(out)


def test_output_under_a_file_is_bad_output(cli, short_paper, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    res = cli("run", short_paper("fig2", duration_s=2), "-o", blocker / "run.h5", "-q")
    assert res.exit_code == 2
    no_traceback(res)
    assert str(blocker) in res.stderr


def test_output_is_a_directory(cli, short_paper, tmp_path):
    d = tmp_path / "dir.h5"
    d.mkdir()
    res = cli("run", short_paper("fig2", duration_s=2), "-o", d, "--force", "-q")
    assert res.exit_code == 2
    no_traceback(res)
    assert "directory" in res.stderr
    assert d.is_dir()


def test_internal_error_exit_1_and_debug_traceback(cli, short_paper, tmp_path, monkeypatch):
    import auvsim.app.runner

    def bug(*a, **k):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(auvsim.app.runner, "simulate", bug)
    sp = short_paper("fig2", duration_s=2)
    res = cli("run", sp, "-o", tmp_path / "o.h5", "-q")
    assert res.exit_code == 1
    no_traceback(res)
    assert "internal error" in res.stderr and "ZeroDivisionError" in res.stderr
    res = cli("run", sp, "-o", tmp_path / "o.h5", "-q", "--debug")
    assert res.exit_code != 0
    assert isinstance(res.exception, ZeroDivisionError)


# -- the real console script ---------------------------------------------------------------------


def _script() -> str:
    exe = shutil.which("auvsim", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    assert exe, "the auvsim console script is not installed"
    return exe


def _proc(*args, cwd):
    env = {**os.environ, "PYTHONWARNINGS": "error::DeprecationWarning", "COLUMNS": "120"}
    return subprocess.run([_script(), *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=120, env=env)


def test_console_script_runs_a_paper_scenario(short_paper, tmp_path):
    sp = short_paper("fig6", duration_s=4)
    p = _proc("run", sp, "-o", "out/run.h5", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    assert (tmp_path / "out" / "run.h5").is_file()
    assert table_verdict(p.stdout) in VERDICTS
    assert table_verdict(p.stdout) == file_verdict(tmp_path / "out" / "run.h5")


def test_console_script_bad_scenario(tmp_path, minimal, write_scenario):
    minimal["controller"]["weights"]["foo"] = 1
    p_s = write_scenario(minimal)
    p = _proc("run", p_s, cwd=tmp_path)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert f"{p_s}: controller.weights.foo: unknown key" in p.stderr
    assert not (tmp_path / "results").exists()


def test_console_script_version(tmp_path):
    p = _proc("--version", cwd=tmp_path)
    assert p.returncode == 0
    assert p.stdout.strip() == f"auvsim {auvsim.__version__}"
    assert "Traceback" not in p.stderr


def test_python_dash_m(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "auvsim", "--version"], cwd=tmp_path, capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 0 and p.stdout.strip() == f"auvsim {auvsim.__version__}"


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_a_cold_kernel_cache_is_announced(cli, short_paper, tmp_path, monkeypatch, command):
    """A first run after an install or an update compiles the kernels for about a minute: the
    command says so in a line before its progress bar, and only then."""
    import auvsim.core.jit
    from auvsim.app.runner import COMPILE_NOTE, compile_note
    from auvsim.mpc.condensed import mpc_build

    sp = short_paper("fig4", duration_s=2)
    extra = ["--offsets", "0:5:5", "--workers", "1"] if command == "sweep" else []
    monkeypatch.setattr(auvsim.core.jit, "cache_is_warm", lambda fn: False)
    res = cli(command, sp, *extra, "-o", tmp_path / "cold.h5")
    assert res.exit_code == 0, res.stderr
    assert COMPILE_NOTE in res.stderr
    monkeypatch.setattr(auvsim.core.jit, "cache_is_warm", lambda fn: fn is not mpc_build)
    assert compile_note(["ltv"]) == compile_note(["nmpc", "lti"]) == COMPILE_NOTE
    assert compile_note(["nmpc"]) == ""  # NMPC does not use the linear MPC's kernels
    monkeypatch.setattr(auvsim.core.jit, "cache_is_warm", lambda fn: None)  # cannot be known: no line
    res = cli(command, sp, *extra, "-o", tmp_path / "warm.h5")
    assert res.exit_code == 0, res.stderr
    assert "compiling" not in res.stderr


def test_message_lines_are_whole_however_long_the_path(cli, short_paper, paper_run, tmp_path, monkeypatch):
    """A line that names a file is one line when piped, whatever the path's length (Rich wraps at 80
    columns off a terminal: "valid scenario file" was split from a long temporary folder)."""
    monkeypatch.delenv("COLUMNS", raising=False)
    deep = Path("d" * 70) / ("e" * 70)
    sp = short_paper("fig6", dest=str(deep / "scenario.yaml"))
    res = cli("validate", sp)
    assert res.exit_code == 0, res.stderr
    assert f"{sp}: valid scenario file" in res.stdout.splitlines()
    _, h5, _ = paper_run("fig3")
    target = tmp_path / deep / "report"
    res = cli("report", h5, "-o", target)
    assert res.exit_code == 0, res.stderr
    assert any(line.startswith(f"report: {target}") and line.endswith("figures)") for line in res.stdout.splitlines())


# the command in a fresh interpreter; prints whether the simulator's compiled part (numba) was
# imported by the time it exited
_IMPORTED_NUMBA = """
import atexit, sys
atexit.register(lambda: print("numba imported:", "numba" in sys.modules))
from auvsim.app.cli import main
sys.argv = ["auvsim"] + sys.argv[1:]
main()
"""


@pytest.mark.parametrize(
    "args",
    [
        ["run", "bad.yaml", "-o", "b.h5"],
        ["report", "missing.h5"],
        ["sweep", "bad.yaml", "--offsets", "0:10:5", "-o", "b.h5"],
    ],
    ids=["refused-run", "missing-report", "refused-sweep"],
)
def test_a_command_that_refuses_its_input_does_not_load_the_simulator(tmp_path, args):
    """A bad scenario or a missing results file is refused before the simulator and its compiled
    kernels are imported (measured: a refused ``auvsim run`` 1.04 -> 0.70 s of CPU)."""
    (tmp_path / "bad.yaml").write_text("name: [\n", encoding="utf-8")
    res = subprocess.run(
        [sys.executable, "-c", _IMPORTED_NUMBA, *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 2, res.stderr
    assert "numba imported: False" in res.stdout, (res.stdout, res.stderr)
    assert not (tmp_path / "b.h5").exists()
