"""auvsim's compile caches (issue 35 item 2, issue 34 item 3), on real cache files:

- a run writes nothing under the installed package: numba's cache of auvsim's kernels lives in the
  user cache (``AUVSIM_CACHE_DIR``, here a tmp folder);
- every cache file carries a sha256 digest that names it, and a damaged file (8, 64 or 4096 bytes
  overwritten at its start, middle or end, truncated, emptied, its digest missing, written by
  another numba, another kernel's file copied over it) is removed with one line on stderr naming
  it, the kernel compiles again, and the numbers are those of an undamaged cache;
- the generated vehicle modules (:mod:`auvsim.vehicle.codegen`) carry a digest too, and numba's
  cache of their ``cfunc`` kernels is digested wherever it lies (``NUMBA_CACHE_DIR`` included);
- ``auvsim cache info`` and ``auvsim cache clear`` show and empty the caches.

Two layers, to keep it fast: whole ``auvsim run`` processes of one small scenario (2 s) for the
damage that crashed runs before (issue 34), on the smallest kernel the run loads from disk, its
cache seeded from the suite's own (compiled once); and the full matrix of damage on small kernels,
one a case, in each way auvsim caches one (its ``kernel`` decorator; numba's ``cache=True``, njit
and cfunc, in a module under the cache root, as the generated vehicle modules are), two processes
for the whole matrix (every kind of check on each way, two overwrites on auvsim's decorator; every
damage on every way under ``-m thorough``, as are the 20 draws of random damage to every cache
file of a run, issue 34's done-when, which ``benchmarks/cache_damage.py`` runs on a paper case).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from auvsim.core.jit import COMPILED, PREBUILT_DIR

pytestmark = pytest.mark.skipif(not COMPILED, reason="numba is not installed or AUVSIM_NUMBA=0")

PACKAGE = Path(__import__("auvsim").__file__).resolve().parent
SCENARIO = {
    "name": "cachecase",
    "duration_s": 2.0,
    "dt_s": 0.2,
    "seed": 3,
    "initial": {"offset_m": 5.0},
    "reference": {"altitude_m": 50.0},
    "seafloor": {"model": "flat"},
    "controller": {"model": "lti", "horizon_steps": 10, "weights": {"mode": "constant"}},
}
# runs the command in-process, then prints which kernels came from a disk cache (one JSON line)
_PROBE = """
import json, sys
from numba.core.dispatcher import Dispatcher
from auvsim.app.cli import main
sys.argv = ["auvsim"] + sys.argv[1:]
try:
    main()
except SystemExit as exc:
    code = exc.code
hit = []
for name, mod in list(sys.modules.items()):
    if name.startswith("auvsim"):
        for obj in vars(mod).values():
            if isinstance(obj, Dispatcher) and sum(obj.stats.cache_hits.values()):
                hit.append([obj._cache._cache_file._index_path,
                            obj._cache.prebuilt._index_path if obj._cache.prebuilt else None])
print("PROBE", json.dumps({"code": code, "hit": sorted(set(map(tuple, hit)))}))
"""


def _env(cache: Path, prebuilt: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "AUVSIM_NUMBA")}
    # Python's bytecode where it always is (what _listing compares leaves .pyc files out): a
    # PYTHONPYCACHEPREFIX of each case's own made every process compile numpy's, SciPy's and numba's
    # bytecode again, and with PYTHONDONTWRITEBYTECODE set (as in CI) it did so every time (3-4 s a run)
    env.update(AUVSIM_CACHE_DIR=str(cache), AUVSIM_PREBUILT_DIR=str(prebuilt))
    return env


def _run(workdir: Path, cache: Path, prebuilt: Path, out: str, probe: bool = False):
    args = ["run", str(workdir / "scenario.yaml"), "-o", str(workdir / out), "--force", "-q"]
    cmd = [sys.executable, "-c", _PROBE, *args] if probe else [sys.executable, "-m", "auvsim", *args]
    return subprocess.run(
        cmd, capture_output=True, text=True, env=_env(cache, prebuilt), cwd=workdir, stdin=subprocess.DEVNULL
    )


def _listing(root: Path) -> dict:
    """Every file under ``root`` but Python's bytecode, with its size and mtime."""
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in root.rglob("*")
        if p.is_file() and p.suffix != ".pyc"
    }


def _datasets(h5: Path) -> dict:
    import h5py

    found = {}
    with h5py.File(h5, "r") as f:
        f.visititems(lambda name, obj: found.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return found


# wall-clock measurements, which differ between any two runs (as in tests/test_golden.py)
TIMING = ("solve_time_s", "step_time_s", "solve_time", "wall_time_s")


def _same_numbers(a: Path, b: Path) -> None:
    da, db = _datasets(a), _datasets(b)
    assert sorted(da) == sorted(db)
    compared = [n for n in da if n.rsplit("/", 1)[-1] not in TIMING and not n.endswith("_ms")]
    assert len(compared) >= 5, sorted(da)
    for name in compared:
        x, y = np.asarray(da[name]), np.asarray(db[name])
        if x.dtype.kind in "fc":
            assert np.array_equal(x, y, equal_nan=True), name
        else:
            assert np.array_equal(x, y), name


def _copy_verified(src: Path, dst: Path) -> None:
    """A copy of the numba cache folder ``src`` (another test's processes may be writing into it)
    holding only the files whose sha256 digest beside them holds: a file caught between its bytes
    and its digest is left out (and its kernel compiles), not counted as damage later."""
    import hashlib

    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("*.tmp*"))
    for f in [*dst.rglob("*.nbi"), *dst.rglob("*.nbc")]:
        d = Path(f"{f}.sha256")
        ok = d.is_file() and d.read_text().split()[:1] == [hashlib.sha256(f.read_bytes()).hexdigest()]
        if not ok:
            f.unlink()
            d.unlink(missing_ok=True)


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """(workdir, cache, prebuilt, kernel files, golden h5): a cache of the run's kernels in which the
    smallest kernel the run loads from a disk cache lies, and the run file of a warm run on it.

    The kernels are compiled once into the suite's own cache (``cache_root()``: the user's, or
    ``AUVSIM_CACHE_DIR``; warm after any other test that ran a kernel, so this costs a run), then
    copied: each case damages a copy of its own."""
    from auvsim.app.prebuild import is_current
    from auvsim.core.cachedir import cache_root

    work = tmp_path_factory.mktemp("cachecase")
    (work / "scenario.yaml").write_text(yaml.safe_dump(SCENARIO), encoding="utf-8")
    cache, prebuilt = work / "cache", work / "prebuilt"
    if is_current(PREBUILT_DIR):
        shutil.copytree(PREBUILT_DIR, prebuilt)
    else:
        prebuilt.mkdir()  # none: every kernel compiles into the cache
    before = _listing(PACKAGE)
    shared = cache_root()
    first = _run(work, shared, prebuilt, "first.h5")  # compiles into the suite's cache where it is cold
    assert first.returncode == 0, first.stderr
    (cache / "kernels").parent.mkdir(parents=True)
    if (shared / "kernels").is_dir():
        _copy_verified(shared / "kernels", cache / "kernels")
    probe = _run(work, cache, prebuilt, "golden.h5", probe=True)  # which kernels it loads from disk
    assert probe.returncode == 0, probe.stderr
    hit = json.loads(probe.stdout.split("PROBE ", 1)[1])["hit"]
    assert hit, probe.stdout

    def data_of(index):
        return sorted(Path(index).parent.glob(Path(index).name[: -len(".nbi")] + ".*.nbc"))

    def size(pair):  # a kernel of one data file (one signature, one CPU), the smallest
        index = Path(pair[0]) if Path(pair[0]).exists() else Path(pair[1] or "")
        files = data_of(index) if index.name else []
        return sum(f.stat().st_size for f in files) if len(files) == 1 else 1 << 60

    index, in_prebuilt = min(hit, key=size)
    assert size((index, in_prebuilt)) < 1 << 60, hit
    # not in the prebuilt copy (where a wheel's prebuilt kernels are, as under CI): a damaged file of it in
    # the user cache must make it compile, not load the prebuilt version
    held = bool(in_prebuilt) and Path(in_prebuilt).exists()
    if held:
        for f in [Path(in_prebuilt), *data_of(in_prebuilt)]:
            for g in (f, Path(f"{f}.sha256")):
                g.unlink(missing_ok=True)
    if held or not Path(index).exists():
        # it may have come from the prebuilt copy (the user cache's index, if any, of another signature):
        # a run compiles it into the user cache now, or loads it from there
        again = _run(work, cache, prebuilt, "golden.h5")
        assert again.returncode == 0, again.stderr
    assert len(data_of(index)) == 1, data_of(index)  # the one data file the runs load
    files = {"nbi": Path(index), "nbc": data_of(index)[0]}
    assert all(f.is_file() and Path(f"{f}.sha256").is_file() for f in files.values()), files
    assert "compiled-kernel cache" not in probe.stderr, probe.stderr
    # the runs compiled at least the kernel of `files` (into a user cache) and wrote nothing here
    assert _listing(PACKAGE) == before, "a run wrote under the package"
    return work, cache, prebuilt, files, work / "golden.h5"


def test_a_run_writes_nothing_under_the_package_and_caches_in_the_user_cache(pristine):
    """The fixture's runs left the package as it was (each damage case below, which compiles a kernel
    again, checks it too); here: the kernels are in the user cache, each with its digest (which names
    it), and none beside the sources."""
    import hashlib

    _work, cache, _prebuilt, files, _golden = pristine
    assert all(f.is_relative_to(cache / "kernels") for f in files.values())
    assert not [p for p in PACKAGE.rglob("*") if p.suffix in (".nbi", ".nbc") and "_kernel_cache" not in p.parts]
    found = [*(cache / "kernels").rglob("*.nbi"), *(cache / "kernels").rglob("*.nbc")]
    assert len(found) >= 2
    for f in found:
        assert Path(f"{f}.sha256").read_text().split()[:2] == [hashlib.sha256(f.read_bytes()).hexdigest(), f.name]


def _damage(path: Path, how: str, other: Path | None = None) -> None:
    """Real damage to the cache file ``path`` (``other``: a cache file of another kernel)."""
    data = bytearray(path.read_bytes())
    digest = Path(f"{path}.sha256")
    if how == "truncate":
        path.write_bytes(bytes(data[: len(data) // 2]))
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "no digest":  # a foreign file, or one of an auvsim before digests
        digest.unlink()
    elif how == "other numba":  # the digest holds, but another numba and llvmlite wrote it
        first = digest.read_text().splitlines()[0]
        digest.write_text(f"{first}\n# numba 0.59.1 llvmlite 0.42.0\n")
    elif how == "foreign":  # another kernel's file copied over it, with its own (valid) digest
        shutil.copyfile(other, path)
        shutil.copyfile(f"{other}.sha256", digest)
    else:  # "N@where": N bytes overwritten (with bytes that differ from them) at the start, middle or end
        n, where = how.split("@")
        n = min(int(n), len(data))
        start = {"start": 0, "middle": (len(data) - n) // 2, "end": len(data) - n}[where]
        noise = np.random.default_rng(n).integers(0, 256, n, dtype=np.uint8)
        for i in range(n):
            data[start + i] = int(noise[i]) if int(noise[i]) != data[start + i] else data[start + i] ^ 0xFF
        path.write_bytes(bytes(data))


OVERWRITES = [f"{n}@{where}" for n in (8, 64, 4096) for where in ("start", "middle", "end")]
DAMAGE = [*OVERWRITES, "truncate", "empty", "no digest", "other numba", "foreign"]
# through whole `auvsim run`s: the damage that crashed runs before digests (issue 34), on both kinds
RUN_CASES = [
    ("nbc", "64@middle"),
    ("nbi", "8@start"),
    pytest.param("nbc", "4096@end", marks=pytest.mark.thorough),
]  # each a run; the matrix below has all


@pytest.mark.parametrize("kind,how", RUN_CASES)
def test_a_damaged_cache_file_is_removed_and_the_run_gives_the_same_numbers(pristine, tmp_path, kind, how):
    work, cache, prebuilt, files, golden = pristine
    mine = tmp_path / "cache"
    shutil.copytree(cache, mine)
    target = mine / files[kind].relative_to(cache)
    _damage(target, how)
    before = _listing(PACKAGE)
    res = _run(work, mine, prebuilt, f"{tmp_path.name}.h5")
    assert res.returncode == 0, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if "compiled-kernel cache" in ln]
    assert len(lines) == 1 and str(target) in lines[0] and "Traceback" not in res.stderr, res.stderr
    _same_numbers(golden, work / f"{tmp_path.name}.h5")
    # compiled again into the user cache, with a fresh digest, and nothing written under the package
    assert _listing(PACKAGE) == before, "a run wrote under the package"
    assert target.is_file() and Path(f"{target}.sha256").is_file()
    if (kind, how) == ("nbc", "64@middle"):  # the next run loads it without a word
        again = _run(work, mine, prebuilt, f"{tmp_path.name}.h5")
        assert again.returncode == 0 and "compiled-kernel cache" not in again.stderr, again.stderr


# Every damage on both kinds of file, for each way auvsim caches a kernel: its own decorator
# (auvsim.core.jit.kernel), and numba's cache=True (njit, cfunc) in a module under auvsim's cache
# root, as the generated vehicle modules are. One small kernel a case, each in a module of its own,
# so that two processes serve the whole matrix: one compiles every kernel, the damage is done, one
# loads them all.
TINY = {
    "kernel": (
        "src",
        "from auvsim.core.jit import kernel\n\n@kernel\ndef f(x):\n    return {k}.0 * x + 0.25\n",
        "f(1.5)",
    ),
    "njit": (
        "cache/models",
        "import numba\nimport auvsim.core.jit\n\n@numba.njit(cache=True)\ndef f(x):\n    return {k}.0 * x + 0.25\n",
        "f(1.5)",
    ),
    "cfunc": (
        "cache/models",
        "import numba\nimport auvsim.core.jit\n\n@numba.cfunc('float64(float64)', cache=True)\n"
        "def f(x):\n    return {k}.0 * x + 0.25\n",
        "f.ctypes(1.5)",
    ),
}
# The everyday profile keeps, for each way, every kind of check (bytes, length, digest, compilers,
# name): on auvsim's decorator two overwrites (the first bytes and the last 4096, where the file's
# header and its end are) and both changes of length; on numba's cache=True (njit, cfunc), whose
# files go through the same checked reader (auvsim.core.kernelcache.read_verified) by another cache
# class, one of each. The thorough profile runs every damage on every way (each case is a kernel
# compiled twice: 84 cases were a third of this file's time; the other seven overwrites of auvsim's
# decorator meet the same digest check as these two).
EVERYDAY = {
    "kernel": ("8@start", "4096@end", "truncate", "empty", "no digest", "other numba", "foreign"),
    "njit": ("64@middle", "empty", "no digest", "other numba", "foreign"),
}
EVERYDAY["cfunc"] = ("8@start", "truncate", "no digest", "other numba", "foreign")
MATRIX = [(way, kind, how) for way in TINY for kind in ("nbi", "nbc") for how in DAMAGE]
MATRIX_PARAMS = [
    pytest.param(*case, marks=() if case[2] in EVERYDAY[case[0]] else pytest.mark.thorough) for case in MATRIX
]


def _thorough_selected(config) -> bool:
    return "thorough" in (config.getoption("markexpr") or "")


_TINY_RUN = """
import importlib, json, sys
sys.path[:0] = sys.argv[1].split("|")
out = {}
for name in sys.argv[2:]:
    mod = importlib.import_module(name)
    value = eval(mod.CALL, vars(mod))
    hits = mod.f.cache_hits if hasattr(mod.f, "_wrapper_address") else sum(mod.f.stats.cache_hits.values())
    out[name] = [value, hits]
print("TINY", json.dumps(out))
"""


def _tiny(root: Path, names: list, folders: list, numba_cache_dir: Path | None = None):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "AUVSIM_NUMBA")}
    env.update(AUVSIM_CACHE_DIR=str(root / "cache"), PYTHONDONTWRITEBYTECODE="1")
    if numba_cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(numba_cache_dir)
    res = subprocess.run(
        [sys.executable, "-c", _TINY_RUN, "|".join(map(str, folders)), *names],
        capture_output=True,
        text=True,
        env=env,
        cwd=root,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.split("TINY ", 1)[1]), res.stderr


@pytest.fixture(scope="module")
def tiny_matrix(tmp_path_factory, request):
    """{case: (damaged file, value before, (value, cache hits) after, its warning lines)} and the
    loading run's stderr: every case of :data:`MATRIX` that the profile runs (:data:`EVERYDAY`, or
    all under -m thorough) plus an undamaged control per way."""
    root = tmp_path_factory.mktemp("tiny")
    names, cases = {}, {}
    every = _thorough_selected(request.config)
    matrix = [case for case in MATRIX if every or case[2] in EVERYDAY[case[0]]]
    for i, case in enumerate([*matrix, *((way, None, None) for way in TINY)]):
        way = case[0]
        folder, source, call = TINY[way]
        name = f"tiny_{way}_{i}"
        (root / folder).mkdir(parents=True, exist_ok=True)
        (root / folder / f"{name}.py").write_text(source.format(k=i + 1) + f"CALL = {call!r}\n")
        names[case] = name
    folders = sorted({root / TINY[way][0] for way in TINY})
    first, _ = _tiny(root, list(names.values()), folders)
    assert all(hits == 0 for _v, hits in first.values()), first  # each compiled, none loaded

    def files_of(name):
        found = {f.suffix[1:]: f for f in root.rglob(f"{name}.*") if f.suffix in (".nbi", ".nbc")}
        assert sorted(found) == ["nbc", "nbi"] and all(Path(f"{f}.sha256").is_file() for f in found.values()), found
        return found

    for case, name in names.items():
        _way, kind, how = case
        if kind is None:
            continue
        other = files_of(names[(case[0], None, None)])[kind]  # the control's file, for "foreign"
        target = files_of(name)[kind]
        _damage(target, how, other=other)
        cases[case] = (target, first[name][0])
    after, stderr = _tiny(root, list(names.values()), folders)
    lines = stderr.splitlines()
    found = {
        case: (target, value, after[names[case]], [ln for ln in lines if str(target) in ln])
        for case, (target, value) in cases.items()
    }
    controls = {way: (first[names[(way, None, None)]][0], after[names[(way, None, None)]]) for way in TINY}
    return found, controls, stderr


@pytest.mark.parametrize("way,kind,how", MATRIX_PARAMS)
def test_every_damage_of_every_kind_of_cache_file_recompiles_with_one_line(tiny_matrix, way, kind, how):
    found, _controls, stderr = tiny_matrix
    target, before, (value, hits), lines = found[(way, kind, how)]
    assert "Traceback" not in stderr and "LLVM ERROR" not in stderr
    assert value == before, (value, before)  # the same number, from a kernel compiled again
    assert hits == 0  # the damaged file was not loaded
    assert len(lines) == 1 and "compiled-kernel cache file" in lines[0] and "compiled again" in lines[0], lines
    # written again, with a digest that names it and holds
    import hashlib

    assert Path(f"{target}.sha256").read_text().split()[:2] == [
        hashlib.sha256(target.read_bytes()).hexdigest(),
        target.name,
    ]


def test_an_undamaged_small_kernel_loads_from_its_cache_without_a_word(tiny_matrix):
    found, controls, stderr = tiny_matrix
    for way, (before, (value, hits)) in controls.items():
        assert value == before and hits == 1, way
    # one line for each damaged file, and none besides
    assert len([ln for ln in stderr.splitlines() if "compiled-kernel cache file" in ln]) == len(found), stderr


def test_with_numba_cache_dir_set_the_caches_are_digested_too(tmp_path):
    """``NUMBA_CACHE_DIR`` moves numba's cache files out of auvsim's cache root (a generated vehicle
    module's ``cfunc`` cache among them): they are digested and checked all the same."""
    import hashlib

    numba_dir = tmp_path / "numba"
    cases = {
        ("kernel", "nbc"): "tiny_nd_kernel",
        ("cfunc", "nbc"): "tiny_nd_cfunc",
        ("cfunc", "nbi"): "tiny_nd_cfunc_i",
    }
    for i, ((way, _kind), name) in enumerate(cases.items()):
        folder, source, call = TINY[way]
        (tmp_path / folder).mkdir(parents=True, exist_ok=True)
        (tmp_path / folder / f"{name}.py").write_text(source.format(k=i + 7) + f"CALL = {call!r}\n")
    folders = sorted({tmp_path / TINY[way][0] for way, _ in cases})
    first, _ = _tiny(tmp_path, list(cases.values()), folders, numba_dir)
    targets = {}
    for (_way, kind), name in cases.items():
        found = [f for f in numba_dir.rglob(f"{name}.*") if f.suffix == f".{kind}"]
        assert len(found) == 1 and Path(f"{found[0]}.sha256").is_file(), (name, found)
        targets[name] = found[0]
        _damage(found[0], "64@middle")
    after, stderr = _tiny(tmp_path, list(cases.values()), folders, numba_dir)
    assert "Traceback" not in stderr
    for name, target in targets.items():
        assert after[name] == [first[name][0], 0], name  # the same number, compiled again
        assert len([ln for ln in stderr.splitlines() if str(target) in ln]) == 1, stderr
        assert Path(f"{target}.sha256").read_text().split()[0] == hashlib.sha256(target.read_bytes()).hexdigest()


@pytest.mark.parametrize(
    "how", ["64@middle", *(pytest.param(h, marks=pytest.mark.thorough) for h in ("empty", "no digest"))]
)
def test_a_damaged_generated_vehicle_module_is_generated_again(pristine, tmp_path, how):
    """The vehicle model's generated module (codegen, under ``cache/models``) carries a digest too:
    damaged, emptied or without its digest, it is removed with one line, generated again, and the
    run gives the same numbers."""
    import hashlib

    work, cache, prebuilt, _files, golden = pristine
    mine = tmp_path / "cache"
    shutil.copytree(cache, mine)
    modules = sorted((mine / "models").glob("*.py"))
    assert modules and all(Path(f"{m}.sha256").is_file() for m in modules), modules
    target = modules[0]
    _damage(target, how)
    res = _run(work, mine, prebuilt, f"{tmp_path.name}.h5")
    assert res.returncode == 0, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if "compiled-kernel cache" in ln]
    assert len(lines) == 1 and str(target) in lines[0] and "Traceback" not in res.stderr, res.stderr
    _same_numbers(golden, work / f"{tmp_path.name}.h5")
    assert Path(f"{target}.sha256").read_text().split()[:2] == [
        hashlib.sha256(target.read_bytes()).hexdigest(),
        target.name,
    ]


def test_a_damaged_prebuilt_file_is_passed_over_not_removed(pristine, tmp_path):
    """A prebuilt folder (under the installed package) is never written: a damaged file there is
    named once and passed over; the kernel compiles into the user cache; the numbers are the same."""
    work, cache, prebuilt, files, golden = pristine
    shipped, mine = tmp_path / "prebuilt", tmp_path / "cache"
    shutil.copytree(prebuilt, shipped)
    shutil.copytree(cache, mine)
    rel = {k: f.relative_to(cache / "kernels") for k, f in files.items()}
    (shipped / rel["nbi"].parent).mkdir(parents=True, exist_ok=True)
    for f in files.values():  # the kernel's files move from the user cache to the prebuilt folder
        for g in (Path(f"{f}.sha256"), f):
            shutil.copy2(g, shipped / g.relative_to(cache / "kernels"))
            (mine / g.relative_to(cache)).unlink()
    target = shipped / rel["nbi"]
    _damage(target, "64@middle")
    res = _run(work, mine, shipped, "prebuilt.h5")
    assert res.returncode == 0, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if "compiled-kernel cache" in ln]
    assert len(lines) == 1 and str(target) in lines[0] and "passed over" in lines[0], res.stderr
    assert target.is_file() and Path(f"{target}.sha256").is_file(), "a prebuilt file was removed"
    assert (mine / files["nbi"].relative_to(cache)).is_file()  # compiled into the user cache instead
    _same_numbers(golden, work / "prebuilt.h5")


# Issue 34's done-when: 64 random bytes at a random place of every cache file, 20 draws, each run exits 0
# with the same numbers. Every draw compiles every kernel the run loads again (minutes on two busy
# cores), hence the thorough profile; benchmarks/cache_damage.py runs the same 20 draws on a whole
# paper case against its golden numbers (tests/data) and prints what each draw's run said.
@pytest.mark.thorough
@pytest.mark.parametrize("draw", range(20))
def test_64_random_bytes_at_a_random_place_of_every_cache_file(pristine, tmp_path, draw):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from cache_damage import cache_files, judge, one_draw

    work, cache, prebuilt, files, golden = pristine
    assert len(cache_files(cache, prebuilt)) >= 2
    before = _listing(PACKAGE)
    res, damaged, out = one_draw(1000 + draw, work / "scenario.yaml", cache, prebuilt, tmp_path)
    seen = judge(res, damaged)
    assert res.returncode == 0 and not seen["crashed"], res.stderr
    # every damaged file that the run read is named on one line of its own, and no other file
    assert seen["lines"] and not seen["stray"], res.stderr
    assert len(seen["lines"]) == len(set(seen["lines"])) <= len(damaged)
    named = tmp_path / "cache" / files["nbi"].relative_to(cache)  # the kernel the fixture found loaded
    assert [ln for ln in seen["lines"] if str(named) in ln], res.stderr
    _same_numbers(golden, out)
    assert _listing(PACKAGE) == before, "a run wrote under the package"


def test_cache_info_and_clear(cli, tmp_path, monkeypatch):
    monkeypatch.setenv("AUVSIM_CACHE_DIR", str(tmp_path / "c"))
    for rel, size in (
        ("kernels/mpc/a.nbi", 10),
        ("kernels/mpc/a.nbi.sha256", 5),
        ("models/m.py", 7),
        ("trims/t.json", 3),
        ("quantiles/q.json", 4),
    ):
        (tmp_path / "c" / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "c" / rel).write_bytes(b"x" * size)
    keep = tmp_path / "c" / "results.txt"  # not a kind of auvsim's: never removed
    keep.write_text("mine")
    res = cli("cache", "info")
    assert res.exit_code == 0, res.stderr
    assert f"kernels: {tmp_path / 'c' / 'kernels'}: 2 files, 15 B" in res.stdout
    assert f"models: {tmp_path / 'c' / 'models'}: 1 files, 7 B" in res.stdout
    assert f"trims: {tmp_path / 'c' / 'trims'}: 1 files, 3 B" in res.stdout
    assert f"quantiles: {tmp_path / 'c' / 'quantiles'}: 1 files, 4 B" in res.stdout
    assert "prebuilt: " in res.stdout
    res = cli("cache", "clear")
    assert res.exit_code == 0, res.stderr
    assert "kernels: removed 2 files" in res.stdout and "models: removed 1 files" in res.stdout
    assert "trims: removed 1 files" in res.stdout and "quantiles: removed 1 files" in res.stdout
    assert not any((tmp_path / "c" / kind).exists() for kind in ("kernels", "models", "trims", "quantiles"))
    assert keep.read_text() == "mine"
    assert "nothing to clear" in cli("cache", "clear").stdout
    assert "kernels: " in cli("cache", "info").stdout and "not there" in cli("cache", "info").stdout


def test_cache_clear_names_a_file_it_could_not_remove(cli, tmp_path, monkeypatch):
    import auvsim.app.cache as cache

    monkeypatch.setenv("AUVSIM_CACHE_DIR", str(tmp_path / "c"))
    (tmp_path / "c" / "kernels").mkdir(parents=True)
    (tmp_path / "c" / "kernels" / "a.nbi").write_bytes(b"x")
    stuck = tmp_path / "c" / "kernels" / "a.nbi"

    def rmtree(path, onexc=None, onerror=None):  # as on a read-only file system
        exc = PermissionError(13, "Permission denied")
        if onexc is not None:
            onexc(os.unlink, str(stuck), exc)
        else:
            onerror(os.unlink, str(stuck), (PermissionError, exc, None))

    monkeypatch.setattr(cache.shutil, "rmtree", rmtree)
    res = cli("cache", "clear")
    assert res.exit_code == 2, (res.stdout, res.stderr)
    assert res.stderr.strip() == f"error: {stuck}: could not be removed (Permission denied)", res.stderr
    assert res.stdout.strip() == f"kernels: removed 0 files of 1 from {tmp_path / 'c' / 'kernels'}", res.stdout
