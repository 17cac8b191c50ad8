"""Shared fixtures for the end-to-end tests of the ``auvsim`` command and its files.

Tests get everything through fixtures (no ``from conftest import``), so that the
suite works whether or not ``tests`` becomes a package.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import pytest
import yaml
from small_scenario import BASE

# The suite gives the same answers whatever the caller's shell holds: variables that change what
# Rich prints (colour, width) or where numba compiles and loads auvsim's kernels are not passed on
# to the code under test nor to the processes it starts. (AUVSIM_NUMBA=0 is kept: it runs the
# suite on the pure-Python path on purpose.)
for _var in (
    "FORCE_COLOR",
    "NO_COLOR",
    "CLICOLOR_FORCE",
    "COLUMNS",
    "LINES",
    "TTY_COMPATIBLE",
    "TTY_INTERACTIVE",
    "AUVSIM_PREBUILT_DIR",
    "AUVSIM_PREBUILD_INTO",
    "NUMBA_DISABLE_JIT",
    "NUMBA_CACHE_DIR",
    "NUMBA_CPU_NAME",
    "NUMBA_CPU_FEATURES",
):
    os.environ.pop(_var, None)

ROOT = Path(__file__).resolve().parents[1]
PAPER_DIR = ROOT / "scenarios" / "paper"
PAPER_SCENARIOS = sorted(PAPER_DIR.glob("*.yaml"))
VERDICTS = {"converged", "converged, oscillating", "not converged", "diverged", "collision", "stalled", "unreliable"}

# A small valid scenario (flat floor, short run): the base the validation tests break.
MINIMAL = dict(BASE, name="minimal")


def fresh_venv(where: Path) -> tuple[Path, Path]:
    """A new virtual environment at ``where`` without pip of its own that sees this environment's
    packages (auvsim, pip, setuptools; their .pth files processed, so an editable auvsim is one)
    after its own: returns its python and its site-packages folder. Packages pip-installed into
    it are its alone."""
    import subprocess
    import sys
    import sysconfig

    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(where)], check=True, stdin=subprocess.DEVNULL)
    py = where / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    Path(site, "parent.pth").write_text(f"import site; site.addsitedir({sysconfig.get_paths()['purelib']!r})\n")
    return py, Path(site)


def minimal_dict() -> dict:
    """A fresh deep copy of :data:`MINIMAL` (tests may mutate it)."""
    return yaml.safe_load(yaml.safe_dump(MINIMAL))


def set_top_level(text: str, key: str, value) -> str:
    """Replace the value of one top-level ``key: value`` line, keeping every other byte."""
    pat = re.compile(rf"^{re.escape(key)}:[^\n]*$", re.M)
    new, n = pat.subn(f"{key}: {value}", text, count=1)
    assert n == 1, f"top-level key {key!r} not found"
    return new


@pytest.fixture
def write_scenario(tmp_path):
    """``write_scenario(content, name="scenario.yaml") -> Path``.

    ``content`` is YAML text (written verbatim) or a mapping (dumped with ``yaml.safe_dump``).
    """

    def _write(content, name: str = "scenario.yaml") -> Path:
        p = tmp_path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if not isinstance(content, str):
            content = yaml.safe_dump(content, sort_keys=False)
        p.write_text(content, encoding="utf-8")
        return p

    return _write


def copy_paper(scenario, dest_dir: Path, duration_s: float = 5, dest: str | None = None, **top_level) -> Path:
    """Copy a paper scenario into ``dest_dir``, changing only the ``duration_s`` line (and any other
    top-level ``key: value`` line given as a keyword): comments and everything else stay as they were."""
    src = Path(scenario)
    if not src.is_file():
        src = PAPER_DIR / (src.name if src.suffix == ".yaml" else f"{src.name}.yaml")
    text = src.read_text(encoding="utf-8")
    if duration_s is not None:
        text = set_top_level(text, "duration_s", duration_s)
    for k, v in top_level.items():
        text = set_top_level(text, k, v)
    out = Path(dest_dir) / (dest or src.name)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    return out


def paper_path(stem: str) -> Path:
    """The paper scenario whose file name starts with ``stem`` (e.g. ``"fig3"``)."""
    (hit,) = [p for p in PAPER_SCENARIOS if p.name.startswith(stem)]
    return hit


@pytest.fixture
def short_paper(tmp_path):
    """``short_paper(stem_or_path, duration_s=5, dest=None, **top_level) -> Path`` (see :func:`copy_paper`);
    ``stem_or_path`` is a path or the start of a paper scenario's file name, e.g. ``"fig6"``."""

    def _copy(scenario, duration_s: float = 5, dest: str | None = None, **top_level) -> Path:
        src = Path(scenario)
        if not src.is_file():
            src = paper_path(str(scenario))
        return copy_paper(src, tmp_path, duration_s, dest, **top_level)

    return _copy


@pytest.fixture(scope="session")
def paper_run(tmp_path_factory):
    """``paper_run(stem, duration_s=5, **top_level) -> (scenario_path, h5_path, result)``.

    Runs a (shortened) paper scenario once per session through ``auvsim run -q`` in-process and
    caches it; ``duration_s=None`` keeps the full length. Asserts exit code 0 and the file.
    """
    from typer.testing import CliRunner

    from auvsim.app.cli import app

    cache: dict = {}

    def _run(stem: str, duration_s: float | None = 5, **top_level):
        key = (stem, duration_s, tuple(sorted(top_level.items())))
        if key not in cache:
            d = tmp_path_factory.mktemp(f"run-{stem}")
            sp = copy_paper(paper_path(stem), d, duration_s, **top_level)
            h5 = d / "out" / f"{sp.stem}.h5"
            res = CliRunner().invoke(app, ["run", str(sp), "-o", str(h5), "-q"])
            assert res.exit_code == 0, (res.stdout, res.stderr)
            assert h5.is_file()
            cache[key] = (sp, h5, res)
        return cache[key]

    return _run


@pytest.fixture
def cli():
    """``cli(*args) -> Result``: invoke ``auvsim.app.cli.app`` in-process (stdout and stderr separate)."""
    from typer.testing import CliRunner

    from auvsim.app.cli import app

    runner = CliRunner()

    def _invoke(*args):
        return runner.invoke(app, [str(a) for a in args])

    return _invoke


@pytest.fixture
def minimal():
    """A fresh copy of a small valid scenario mapping (flat floor, 4 s), to break in tests."""
    return minimal_dict()


@pytest.fixture
def tmp_leftovers():
    """``tmp_leftovers(dir) -> list``: temporary files ``.NAME.tmp-*`` an atomic writer left behind."""
    return lambda directory: sorted(Path(directory).glob(".*.tmp-*"))


@pytest.fixture
def wait_until():
    """``wait_until(pred, proc=None, what="")``: poll ``pred()`` until it is true. Fails at once if the
    process ``proc`` ends first (naming ``what`` and its exit code). There is no clock: a test waits
    on progress, however slow the machine, and a hang is ended by pytest-timeout with its stack."""
    import time

    def _wait(pred, proc=None, what: str = ""):
        while not pred():
            if proc is not None and proc.poll() is not None:
                pytest.fail(f"the process ended (exit code {proc.returncode}) before {what or 'the condition held'}")
            time.sleep(0.01)

    return _wait


# -- the thorough profile ------------------------------------------------------------------------
# A real-process test family (signals at every phase, side files, edges) has more variants than
# the everyday suite needs to catch a regression: the further signals, timings and targets are
# marked ``thorough`` and skipped unless asked for: ``python -m pytest -m thorough`` runs them
# alone, ``python -m pytest -m "thorough or not thorough"`` everything. The everyday suite keeps
# at least one variant of every family.
def pytest_configure(config):
    config.addinivalue_line(
        "markers", "thorough: a further variant of a real-process test family; run with python -m pytest -m thorough"
    )
    _compile_tree(config)


# -- byte code for the processes the suite starts ---------------------------------------------------
# Where the environment sets PYTHONDONTWRITEBYTECODE (the sandboxes this suite runs in do), Python
# writes no .pyc, and each of the few hundred processes the suite starts (runs, sweeps, reports, the
# sweeps' workers: each imports this tree's package, first on its path) compiled auvsim's 20,000 lines
# of source again, 0.15-0.2 s of CPU each on the 2-core machine. So the controller byte-compiles the
# tree's package once, before the workers start, as Python would have without the variable; each
# process reads the files as it reads its own. The __pycache__ folders are ignored by git and left
# out of the sdist (MANIFEST.in) and the wheel.
def _compile_tree(config) -> None:
    package = ROOT / "auvsim"
    if not sys.dont_write_bytecode or hasattr(config, "workerinput") or not package.is_dir():
        return
    import compileall

    compileall.compile_dir(package, quiet=1)


def pytest_collection_modifyitems(config, items):
    if "thorough" in (config.getoption("markexpr") or ""):
        return
    skip = pytest.mark.skip(reason="thorough profile: python -m pytest -m thorough")
    for item in items:
        if "thorough" in item.keywords:
            item.add_marker(skip)
