"""The scripts in ``examples/`` run (short durations, in a subprocess) and write their figures."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = {
    "horizon_study.py": (["--duration-s", "3", "--horizons", "10:15:5"], ["horizon_study.png", "horizon_study.csv"]),
    "ekf_monte_carlo.py": (["--duration-s", "3", "--seeds", "2", "--workers", "1"], ["ekf_monte_carlo.png"]),
    "custom_seafloor.py": (["--duration-s", "4"], ["custom_seafloor.png", "custom_seafloor.h5", "floor.csv"]),
}


@pytest.mark.parametrize("script", list(EXAMPLES))
def test_example_runs(script, tmp_path):
    pytest.importorskip("xarray")
    args, outputs = EXAMPLES[script]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    res = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args, "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=tmp_path,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stderr
    for name in outputs:
        assert (tmp_path / "out" / name).stat().st_size > 0, name


def test_examples_use_only_the_public_api():
    import auvsim

    for script in EXAMPLES:
        text = (ROOT / "examples" / script).read_text()
        assert "from auvsim" not in text and "import auvsim." not in text, script
        for name in ("load_scenario", "simulate", "run_sweep", "open_run", "open_sweep", "make_scenario"):
            if f"auvsim.{name}" in text:
                assert name in auvsim.__all__
