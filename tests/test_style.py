"""Style is held by ruff (issue 35): the tree passes ``ruff check`` and ``ruff format --check``
with the configuration of ``pyproject.toml`` ([tool.ruff]). Run here so that CI holds it."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _ruff() -> list[str]:
    exe = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    if exe is None:
        pytest.fail("ruff is not installed: it is one of the test extra's packages (pip install '.[test]')")
    return [exe]


@pytest.mark.parametrize(
    "args", [["check", "--no-cache"], ["format", "--check", "--no-cache"]], ids=["check", "format"]
)
def test_the_tree_passes_ruff(args):
    out = subprocess.run([*_ruff(), *args, str(ROOT)], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]


def test_ruff_finds_what_it_is_configured_to_find(tmp_path):
    """The check is not vacuous: a file with an unused import and unsorted imports fails under the
    project's configuration, and an unformatted one fails the format check."""
    bad = tmp_path / "bad.py"
    bad.write_text("import sys\nimport os\nx=1\n")
    conf = ["--config", str(ROOT / "pyproject.toml")]
    found = subprocess.run([*_ruff(), "check", "--no-cache", *conf, str(bad)], capture_output=True, text=True)
    assert found.returncode == 1 and "F401" in found.stdout and "I001" in found.stdout, found.stdout
    fmt = subprocess.run([*_ruff(), "format", "--check", "--no-cache", *conf, str(bad)], capture_output=True, text=True)
    assert fmt.returncode == 1, fmt.stdout
