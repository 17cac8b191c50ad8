"""The scenarios ship with auvsim: ``auvsim run paper/fig6`` works from any directory (from the
checkout in an editable install, from ``auvsim/_data`` in a wheel), ``auvsim scenarios`` lists
them, and the wheel that ``pip install .`` builds carries them and the schemas."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import h5py
import pytest
from conftest import fresh_venv

from auvsim.app.builtin import builtin_scenarios, resolve
from auvsim.core.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]


def test_every_shipped_scenario_is_listed(cli):
    res = cli("scenarios")
    assert res.exit_code == 0, res.stderr
    names = [line.split(":")[0] for line in res.stdout.splitlines() if line.strip()]
    files = sorted(
        p.relative_to(ROOT / "scenarios").with_suffix("").as_posix() for p in (ROOT / "scenarios").rglob("*.yaml")
    )
    assert sorted(names) == files and len(names) >= 12
    assert "paper/fig6_ltv_sdw_50m: LTV internal model, state-dependent input weight" in res.stdout


def test_a_shipped_scenario_runs_by_name_from_any_directory(cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = cli("run", "paper/fig2", "-q")
    assert res.exit_code == 0, res.stderr
    with h5py.File(tmp_path / "results" / "fig2-lti-const-20m.h5") as f:
        assert f["summary"].attrs["verdict"] == "converged"  # the paper's fig. 2: the LTI MPC converges from 20 m


def test_names_resolve_exactly_or_by_a_unique_start(tmp_path, monkeypatch):
    known = builtin_scenarios()
    assert resolve("paper/fig6") == known["paper/fig6_ltv_sdw_50m"]
    assert resolve("paper-large/fig6_ltv_sdw_50m.yaml") == known["paper-large/fig6_ltv_sdw_50m"]
    with pytest.raises(ScenarioError, match="names 6 shipped scenarios: paper/fig2_lti_const_20m, "):
        resolve("paper/fig")
    with pytest.raises(ScenarioError, match="no such file; auvsim scenarios lists"):
        resolve("paper/fig9")
    own = tmp_path / "paper" / "fig6.yaml"  # a file of the user's own wins over the name
    own.parent.mkdir()
    own.write_text("name: mine\n")
    monkeypatch.chdir(tmp_path)
    assert resolve("paper/fig6.yaml") == Path("paper/fig6.yaml")


def test_an_unknown_name_is_exit_2(cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = cli("run", "paper/fig", "-q")
    assert res.exit_code == 2 and "it names 6 shipped scenarios" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "results").exists()


def test_the_wheel_carries_the_scenarios_and_finds_them(tmp_path):
    """``pip wheel`` of a copy of the project (no prebuilt kernels, to stay quick): the scenarios
    and schemas are in it; installed into a fresh environment, ``auvsim scenarios`` lists them
    from the wheel's own copy and a name resolves there."""
    src = tmp_path / "src"
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name) if src.exists() else (src.mkdir(), shutil.copy(ROOT / name, src / name))
    for name in ("_build", "auvsim", "scenarios", "schemas"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "_kernel_cache", "_data"))
    env = {"AUVSIM_PREBUILD": "0", "PIP_DISABLE_PIP_VERSION_CHECK": "1", "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(src),
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path / "dist"),
        ],
        capture_output=True,
        text=True,
        env=env,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    wheel = next((tmp_path / "dist").glob("auvsim-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "auvsim/_data/scenarios/paper/fig6_ltv_sdw_50m.yaml" in names
    assert "auvsim/_data/schemas/scenario.schema.json" in names
    assert not (src / "auvsim" / "_data").exists()  # the staged copies are gone after the build

    py, site = fresh_venv(tmp_path / "fresh")
    res = subprocess.run(
        [str(py), "-m", "pip", "install", "--no-deps", "--no-index", "--ignore-installed", "-q", str(wheel)],
        capture_output=True,
        text=True,
        env=env,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    code = "from auvsim.app.builtin import resolve; print(resolve('paper/fig6'))"
    where = subprocess.run(
        [str(py), "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env, stdin=subprocess.DEVNULL
    )
    assert where.returncode == 0, where.stderr
    assert where.stdout.strip() == str(
        Path(site) / "auvsim" / "_data" / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml"
    )
    listed = subprocess.run(
        [str(py), "-m", "auvsim", "scenarios"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        stdin=subprocess.DEVNULL,
    )
    assert listed.returncode == 0 and "paper-large/fig6_ltv_sdw_50m" in listed.stdout, listed.stderr
