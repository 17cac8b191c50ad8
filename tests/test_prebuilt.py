"""The kernels a wheel carries (auvsim.app.prebuild, _build/auvsim_build.py): a first run loads them
and compiles nothing; a prebuilt folder of another numba, another target or with damaged files
is passed over, and the kernel compiles as without one (with the CLI's one-line note).

The prebuilt folder of the package under test is made by ``pip install .`` (the build backend
writes it into this tree's ``auvsim/_kernel_cache`` before setuptools packs the wheel). Where it
is missing or of other sources (an editable install, an edited kernel) the tests that read it
skip, except under CI, where the README's install command always makes it: there they fail.
"""

from __future__ import annotations

import importlib.util
import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from auvsim.core.jit import COMPILED, PREBUILT_DIR

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not COMPILED, reason="numba is not installed or AUVSIM_NUMBA=0")


def _current_prebuilt() -> Path:
    from auvsim.app.prebuild import is_current

    if not is_current(PREBUILT_DIR):
        msg = f"no current prebuilt kernels in {PREBUILT_DIR} (pip install . makes them)"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    return PREBUILT_DIR


def _python(code: str, tmp_path: Path, **env) -> dict:
    """Run ``code`` in a fresh interpreter whose numba cache is an empty folder of its own; it prints
    one JSON line, returned."""
    full = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"), **env)
    full.pop("AUVSIM_NUMBA", None)
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=full, cwd=ROOT, stdin=subprocess.DEVNULL
    )
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


# every dispatcher of auvsim's modules: compile (cache miss) and load (cache hit) counts
_COUNT = """
import json, sys
from numba.core.dispatcher import Dispatcher
hits = misses = 0
for name, mod in list(sys.modules.items()):
    if name.startswith("auvsim"):
        for obj in vars(mod).values():
            if isinstance(obj, Dispatcher):
                hits += sum(obj.stats.cache_hits.values())
                misses += sum(obj.stats.cache_misses.values())
"""


def test_a_first_run_loads_every_kernel_and_compiles_none(tmp_path):
    """Two paper cases (LTV with the EKF, LTI with the truth estimator) in a process whose numba cache
    is empty: every kernel comes from the prebuilt folder, none compiles, no compile note."""
    _current_prebuilt()
    code = (
        "import auvsim\nfrom auvsim.app.runner import compile_note\nnote = compile_note(['lti', 'ltv'])\n"
        "for f in ('fig6_ltv_sdw_50m', 'fig3_lti_const_50m'):\n"
        "    sc = auvsim.variant(auvsim.load_scenario(f'scenarios/paper/{f}.yaml'), {'duration_s': 2})\n"
        "    if f.startswith('fig3'):\n"
        "        sc = auvsim.variant(sc, {'estimator.kind': 'truth'})\n"
        "    auvsim.simulate(sc)\n" + _COUNT + "print(json.dumps({'hits': hits, 'misses': misses, 'note': note}))"
    )
    out = _python(code, tmp_path)
    assert out["misses"] == 0 and out["hits"] >= 10, out
    assert out["note"] == ""
    # nothing of auvsim's kernels compiled, so nothing saved; the vehicle model's generated kernels are
    # not prebuilt (auvsim.vehicle.codegen compiles them per model; numba caches them in NUMBA_CACHE_DIR
    # under a folder named after the user cache's "models" folder)
    saved = list((tmp_path / "numba-cache").rglob("*.nbi"))
    assert saved == [p for p in saved if p.parent.name.startswith("models")], saved


def _tamper_versions(root: Path):
    for nbi in root.rglob("*.nbi"):
        with open(nbi, "rb") as f:
            pickle.load(f)
            rest = f.read()
        with open(nbi, "wb") as f:
            pickle.dump("0.0.0", f, protocol=-1)
            f.write(rest)


def _tamper_target(root: Path):
    for nbi in root.rglob("*.nbi"):
        with open(nbi, "rb") as f:
            version = pickle.load(f)
            stamp, overloads = pickle.loads(f.read())
        moved = {(k[0], ("aarch64-unknown-linux-gnu",) + tuple(k[1][1:]), k[2]): v for k, v in overloads.items()}
        with open(nbi, "wb") as f:
            pickle.dump(version, f, protocol=-1)
            f.write(pickle.dumps((stamp, moved), protocol=-1))


def _truncate(root: Path, suffix: str):
    for p in root.rglob(f"*{suffix}"):
        p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 3])


@pytest.mark.parametrize("damage", ["another numba", "another target", "truncated data", "garbled index"])
def test_a_prebuilt_folder_that_does_not_fit_is_passed_over(tmp_path, damage):
    """A copy of the prebuilt folder, made unfit: its kernels are not used, the CLI's compile note is
    given, and a kernel called compiles (a cache miss) and computes what its Python source does."""
    src = _current_prebuilt()
    copy = tmp_path / "prebuilt"
    shutil.copytree(src, copy)
    {
        "another numba": _tamper_versions,
        "another target": _tamper_target,
        "truncated data": lambda r: _truncate(r, ".nbc"),
        "garbled index": lambda r: _truncate(r, ".nbi"),
    }[damage](copy)
    code = (
        "import json\nimport numpy as np\nfrom auvsim.app.runner import compile_note\n"
        "from auvsim.core.jit import python_of\n"
        "from auvsim.estimation.algebra import nees\n"
        "e = np.array([0.1, -0.2]); cov = np.array([[2.0, 0.3], [0.3, 1.0]])\n"
        "got = nees(e, cov, np.zeros((2, 2)), np.zeros(2))\n"
        "want = python_of(nees)(e, cov, np.zeros((2, 2)), np.zeros(2))\n"
        "note = compile_note(['ltv'])\n"
        "print(json.dumps({'misses': sum(nees.stats.cache_misses.values()), 'note': note,\n"
        "                  'hits': sum(nees.stats.cache_hits.values()), 'same': bool(got == want)}))"
    )
    out = _python(code, tmp_path, AUVSIM_PREBUILT_DIR=str(copy))
    assert out["same"] and out["misses"] == 1 and out["hits"] == 0, out
    from auvsim.app.runner import COMPILE_NOTE

    assert out["note"] == COMPILE_NOTE


def test_prebuilt_folder_is_current_only_for_its_package_numba_and_python(tmp_path):
    from auvsim.app.prebuild import MANIFEST, _identity, is_current

    assert not is_current(tmp_path)  # no manifest
    (tmp_path / MANIFEST).write_text("{not json", encoding="utf-8")
    assert not is_current(tmp_path)
    ident = _identity()
    (tmp_path / MANIFEST).write_text(json.dumps(dict(ident, kernels=3)), encoding="utf-8")
    assert is_current(tmp_path)
    for key, other in (("stamp", "0" * 64), ("numba", "0.1.0"), ("python", "py27")):
        (tmp_path / MANIFEST).write_text(json.dumps(dict(ident, **{key: other})), encoding="utf-8")
        assert not is_current(tmp_path), key


def _backend():
    spec = importlib.util.spec_from_file_location("auvsim_build", ROOT / "_build" / "auvsim_build.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_build_backend_asks_for_what_the_prebuild_imports(monkeypatch):
    """The wheel build's environment gets auvsim's own dependencies (the prebuild imports auvsim),
    unless AUVSIM_PREBUILD=0, which builds a plain setuptools wheel."""
    import tomllib

    with open(ROOT / "pyproject.toml", "rb") as f:
        deps = tomllib.load(f)["project"]["dependencies"]
    backend = _backend()
    # setuptools' own answer (running it would write egg-info into the tree)
    monkeypatch.setattr(backend._setuptools, "get_requires_for_build_wheel", lambda config_settings=None: [])
    monkeypatch.delenv("AUVSIM_PREBUILD", raising=False)
    assert set(deps) <= set(backend.get_requires_for_build_wheel())
    monkeypatch.setenv("AUVSIM_PREBUILD", "0")
    assert not set(deps) & set(backend.get_requires_for_build_wheel())
