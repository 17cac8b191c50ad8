"""A user's vehicle model from the docs alone (issue 32, item 6).

The recipe of docs/vehicles.md (a vehicle of your own) is a series of code blocks, each marked
with the file of ``examples/glider/`` it belongs to: the blocks must be those files byte for
byte, and run as written (written out as a package in a temporary folder, the docs' unmarked
Python block executed in a real interpreter). The example package, installed by pip into a fresh
environment, is found by its entry point by the real ``auvsim vehicles``, ``validate``, ``run``
and a 2-worker ``sweep``; the run compiles the model's generated kernels into an empty cache, and
the sweep after it writes nothing there (no process of the sweep compiled). The mistakes a new
user makes (a Python ``if`` on a state, Python's ``math`` on a symbol, ``m.tan``, a ``load`` that
unpacks two of ``read_vehicle_file``'s three values, a misspelt key) are exit 2, one line naming
the model, the line of the user's code and the remedy or the key it resembles.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import fresh_venv

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "vehicles.md"
EXAMPLE = ROOT / "examples" / "glider"
MODULE = "auvsim_glider/glider.py"
BLOCK = re.compile(r"(?:<!-- file: (\S+) -->\n)?```(\w+)\n(.*?)\n```\n", re.S)


def recipe() -> str:
    """The vehicle-model recipe of docs/vehicles.md: its section "A vehicle of your own"."""
    text = DOC.read_text()
    start = text.index("## A vehicle of your own")
    return text[start : text.index("\n## ", start + 1)]


def blocks() -> tuple[dict[str, str], list[str]]:
    """The recipe's files (path -> the text its marked blocks make) and its unmarked Python blocks."""
    files: dict[str, list[str]] = {}
    scripts = []
    for m in BLOCK.finditer(recipe()):
        path, lang, body = m.groups()
        if path:
            files.setdefault(path, []).append(body)
        elif lang == "python":
            scripts.append(body + "\n")
    return {p: ("\n\n\n" if p.endswith(".py") else "\n").join(b) + "\n" for p, b in files.items()}, scripts


def env_without_paths() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


KERNELS = ("euler", "stage", "plant", "cont")  # auvsim.vehicle.codegen.KERNELS: one numba cfunc each


def model_cache(root: Path) -> dict[str, tuple[int, int, str]]:
    """Every file of the generated vehicle kernels' cache under ``root`` (``AUVSIM_CACHE_DIR``): the
    generated modules and numba's compiled code beside them, as (mtime in ns, size, sha256). A
    process that generates or compiles a model's kernels writes here (numba writes the index and
    the code of each kernel it compiles, also when it compiles one again)."""
    return {
        str(f.relative_to(root)): (f.stat().st_mtime_ns, f.stat().st_size, hashlib.sha256(f.read_bytes()).hexdigest())
        for f in sorted((root / "models").rglob("*"))
        if f.is_file()
    }


def write_package(where: Path, files: dict[str, str]) -> Path:
    """The recipe's package (module, parameter file, an empty ``__init__``) written into ``where``."""
    prefix = "examples/glider/"
    for path, text in files.items():
        target = where / path.removeprefix(prefix)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text)
    (where / "auvsim_glider" / "__init__.py").write_text("")
    return where


def auvsim_with_module(where: Path, *args: str, cwd: Path):
    """A real ``auvsim`` process that has imported the model from ``where`` first (its register
    line), as an entry point would."""
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import auvsim_glider.glider; "
        "from auvsim.app.cli import main; sys.argv = ['auvsim'] + sys.argv[2:]; main()"
    )
    return subprocess.run(
        [sys.executable, "-c", code, str(where), *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        env=env_without_paths(),
        stdin=subprocess.DEVNULL,
    )


def test_the_recipe_blocks_are_the_example_files():
    files, scripts = blocks()
    assert set(files) == {
        f"examples/glider/{MODULE}",
        "examples/glider/auvsim_glider/glider.yaml",
        "examples/glider/pyproject.toml",
        "examples/glider/glider_dive.yaml",
    }
    for path, text in files.items():
        assert (ROOT / path).read_text() == text, f"{path} differs from its blocks in {DOC.name}"
    assert len(scripts) == 1
    # every name the recipe uses comes from the one documented place, and exists there
    import auvsim.vehicle as v

    for name in (
        "VehicleModel",
        "Quantity",
        "register",
        "Spec",
        "Pos",
        "Finite",
        "NonNeg",
        "read_vehicle_file",
        "validated",
        "VehicleError",
    ):
        assert name in v.__all__ and hasattr(v, name), name
        assert f"`{name}" in recipe(), name
    module = files[f"examples/glider/{MODULE}"]
    assert "from auvsim.vehicle import " in module and "auvsim.core" not in module
    assert "def rates(m, p, s, delta_c)" in module  # the input is not called u, the surge's letter


def test_the_recipe_runs_as_written(tmp_path):
    """The docs' blocks written out as they stand; the docs' script runs the model in-process."""
    files, (script,) = blocks()
    write_package(tmp_path, files)
    (tmp_path / "use.py").write_text(script)
    res = subprocess.run(
        [sys.executable, "use.py"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env_without_paths(),
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stderr
    verdict, shape = res.stdout.strip().rsplit(" ", 2)[0], res.stdout.strip().split(" ")[-2:]
    assert verdict in ("converged", "not converged", "converged, oscillating"), res.stdout
    assert shape == ["(50,", "8)"], res.stdout  # 10 s of 0.2 s steps; u w q theta kappa x_f theta_floor delta


@pytest.mark.thorough  # 30-45 s (a pip install into a fresh venv); the everyday profile finds an
# installed distribution's plug-ins in tests/test_plugins.py, and runs the recipe's file in this one
def test_the_example_installed_is_found_by_run_sweep_vehicles_and_validate(tmp_path):
    """``pip install`` of a copy of examples/glider into a fresh environment: the command finds the
    model by its entry point, lists its full state vector, validates its parameter file as one,
    runs it (the NEES band of the 8-state model) and sweeps it with 2 workers."""
    py, _site = fresh_venv(tmp_path / "fresh")
    env = env_without_paths()
    cache = tmp_path / "cache"  # an empty auvsim cache: the first run must generate and compile the model
    env["AUVSIM_CACHE_DIR"] = str(cache)
    env.pop("NUMBA_CACHE_DIR", None)  # numba then keeps the generated module's compiled code beside it, in cache
    src = tmp_path / "src"
    shutil.copytree(EXAMPLE, src, ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info"))
    res = subprocess.run(
        [str(py), "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index", "-q", str(src)],
        capture_output=True,
        text=True,
        env=env,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    work = tmp_path / "work"
    work.mkdir()

    def auvsim(*args):
        return subprocess.run(
            [str(py), "-m", "auvsim", *args],
            cwd=work,
            capture_output=True,
            text=True,
            env=env,
            stdin=subprocess.DEVNULL,
        )

    res = auvsim("vehicles")
    assert res.returncode == 0, res.stderr
    listed = res.stdout[res.stdout.index("glider: ") :]
    assert (
        "state vector: u [m/s], w [m/s], q [rad/s], theta [rad], kappa [m], x_f [rad/s], theta_floor [rad], delta [rad]"
    ) in listed
    assert "input delta_c [rad]" in listed and "not known" not in listed

    params = work / "my_glider.yaml"
    params.write_text((EXAMPLE / "auvsim_glider" / "glider.yaml").read_text())
    res = auvsim("validate", "my_glider.yaml")
    assert res.returncode == 0 and "my_glider.yaml: valid vehicle file" in res.stdout, res.stdout + res.stderr
    params.write_text(params.read_text().replace("Mdelta:", "Mdleta:"))
    res = auvsim("validate", "my_glider.yaml")
    assert res.returncode == 2
    assert "my_glider.yaml: Mdleta: unknown key; did you mean 'Mdelta'?" in res.stderr, res.stderr
    assert "my_glider.yaml: Mdelta: missing" in res.stderr and "required key is missing" not in res.stderr

    scen = (EXAMPLE / "glider_dive.yaml").read_text().replace("duration_s: 60", "duration_s: 12")
    (work / "dive.yaml").write_text(scen)
    assert model_cache(cache) == {}  # vehicles and validate trace the equations, they do not compile them
    res = auvsim("run", "dive.yaml", "-o", "dive.h5")
    assert res.returncode == 0, res.stdout + res.stderr
    compiled = model_cache(cache)
    modules = [p for p in compiled if p.startswith("models/glider_") and p.endswith(".py")]
    assert len(modules) == 1, sorted(compiled)  # the first run generated the glider's module
    stem = Path(modules[0]).stem
    for k in KERNELS:  # and numba compiled each of its kernels, and cached it there
        assert [p for p in compiled if Path(p).name.startswith(f"{stem}.{k}-") and p.endswith(".nbi")], (k, compiled)
        assert [p for p in compiled if Path(p).name.startswith(f"{stem}.{k}-") and p.endswith(".nbc")], (k, compiled)
    assert "8 states 2.18-17.53" in res.stdout and "6 states" not in res.stdout  # chi-square(8) 2.5 %, 97.5 %
    with h5py.File(work / "dive.h5") as f:
        names = [n.decode() for n in f["state_var"][()]]
        assert names == ["u", "w", "q", "theta", "kappa", "x_f", "theta_floor", "delta"]
        assert np.max(np.abs(f["control/beta_rad"][:])) <= 0.3 + 1e-12  # the model's input bound
        assert np.all(f["solver/status"][:] == 1)
        assert "Zww: -1.5" in f.attrs["vehicle_yaml"]  # load's text: the model's own default file

    (work / "dive.yaml").write_text(scen.replace("duration_s: 12", "duration_s: 4"))
    res = auvsim("sweep", "dive.yaml", "--offsets", "0:10:10", "--seeds", "2", "--workers", "2", "-o", "sweep.h5", "-q")
    assert res.returncode == 0, res.stdout + res.stderr
    # no process of the sweep (its parent's checks, either worker) generated or compiled the model:
    # every file of the cache is the first run's, byte for byte, with the first run's mtime
    assert model_cache(cache) == compiled
    with h5py.File(work / "sweep.h5") as f:
        table = f["cases"][()]
    verdicts = [v.decode() if isinstance(v, bytes) else str(v) for v in table["verdict"]]
    assert len(verdicts) == 4 and "error" not in verdicts, verdicts
    # the Monte Carlo band of an average of 2 NEES of 8 states: chi2(16) / 2, not chi2(12) / 2
    assert "95 % band of the average [3.45, 14.42]" in " ".join(res.stdout.split()), res.stdout
    assert np.all(table["qp_failures"] == 0)
    assert "failed to load" not in res.stderr


def line_of(text: str, fragment: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if fragment in line)


def broken(tmp_path, old: str, new: str) -> tuple[Path, int]:
    """The recipe's package with one line of its module replaced; the replaced line's number."""
    files, _ = blocks()
    key = f"examples/glider/{MODULE}"
    assert old in files[key]
    files[key] = files[key].replace(old, new)
    write_package(tmp_path / "pkg", files)
    scen = tmp_path / "dive.yaml"
    scen.write_text((EXAMPLE / "glider_dive.yaml").read_text().replace("duration_s: 60", "duration_s: 2"))
    return tmp_path / "pkg" / MODULE, line_of(files[key], new.strip().splitlines()[0]) if new.strip() else 0


def test_a_python_if_on_a_state_names_the_model_the_line_and_if_else(tmp_path):
    module, line = broken(
        tmp_path,
        '    d = m.fmin(m.fmax(s["delta"], -p.plane_max_rad), p.plane_max_rad)',
        '    d = s["delta"]\n    if d > p.plane_max_rad:\n        d = p.plane_max_rad',
    )
    res = auvsim_with_module(tmp_path / "pkg", "run", "dive.yaml", "-o", "x.h5", "-q", cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    err = " ".join(res.stderr.split())
    assert (
        f"dive.yaml: vehicle: vehicle model 'glider': its rates raised RuntimeError at {module}:{line + 1} "
        "(if d > p.plane_max_rad:): Cannot compute the truth value of a CasADi symbolic expression; "
    ) in err, err
    assert "m.if_else" in err and "Traceback" not in res.stderr
    assert "default vehicle" not in err and "sx_elem.cpp" not in err
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr  # one line
    assert not (tmp_path / "x.h5").exists()


def test_an_exception_in_the_models_load_names_the_model_and_the_line(tmp_path):
    module, line = broken(
        tmp_path,
        "    data, text, source = read_vehicle_file(file, base_dir)",
        "    data, text = read_vehicle_file(file, base_dir)\n    source = file",
    )
    res = auvsim_with_module(tmp_path / "pkg", "run", "dive.yaml", "-o", "x.h5", "-q", cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    err = " ".join(res.stderr.split())
    assert (
        f"dive.yaml: vehicle: vehicle model 'glider': its load raised ValueError at {module}:{line} "
        "(data, text = read_vehicle_file(file, base_dir)): too many values to unpack (expected 2)"
    ) in err, err
    assert "values too large" not in err
    # auvsim vehicles still lists it, saying why its state vector is not known in full
    res = auvsim_with_module(tmp_path / "pkg", "vehicles", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    listed = " ".join(res.stdout[res.stdout.index("glider: ") :].split())
    assert "whether theta_floor is a state is not known" in listed and f"{module}:{line}" in listed


@pytest.mark.parametrize("where", ["top", "nested"])
def test_a_misspelt_key_of_a_builtin_vehicle_file_names_the_key_it_resembles(where, tmp_path):
    import yaml

    from auvsim.vehicle import VehicleError, default_vehicle_text, vehicle_from_dict

    data = yaml.safe_load(default_vehicle_text())
    if where == "top":
        data["mass_kgg"] = data.pop("mass_kg")
        want = "v.yaml: mass_kgg: unknown key; did you mean 'mass_kg'?"
    else:
        data["rudder"]["chord_c_m"] = data["rudder"].pop("chord_cw_m")
        want = "v.yaml: rudder.chord_c_m: unknown key; did you mean 'chord_cw_m'?"
    with pytest.raises(VehicleError) as exc:
        vehicle_from_dict(data, "v.yaml")
    assert want in exc.value.problems
    data["zzz"] = 1
    with pytest.raises(VehicleError) as exc:
        vehicle_from_dict(data, "v.yaml")
    assert "v.yaml: zzz: unknown key" in exc.value.problems  # nothing alike: no suggestion


def test_validate_asks_the_loader_of_a_model_that_declares_no_spec(tmp_path):
    """Without ``spec=`` the keys cannot tell the file: the model's loader is asked, and its
    messages (with the did-you-mean of ``validated``) are the file's."""
    module, _ = broken(tmp_path, "    spec=GliderSpec,\n", "")
    params = tmp_path / "my_glider.yaml"
    params.write_text((EXAMPLE / "auvsim_glider" / "glider.yaml").read_text())
    res = auvsim_with_module(tmp_path / "pkg", "validate", "my_glider.yaml", cwd=tmp_path)
    assert res.returncode == 0 and "my_glider.yaml: valid vehicle file" in res.stdout, res.stdout + res.stderr
    params.write_text(params.read_text().replace("Mdelta:", "Mdleta:"))
    res = auvsim_with_module(tmp_path / "pkg", "validate", "my_glider.yaml", cwd=tmp_path)
    assert res.returncode == 2
    assert "Mdleta: unknown key; did you mean 'Mdelta'?" in res.stderr and "initial" not in res.stderr, res.stderr


def test_a_math_function_the_namespace_lacks_is_named_with_what_it_has(tmp_path):
    module, line = broken(tmp_path, 'm.sin(s["theta"])', 'm.tan(s["theta"])')
    res = auvsim_with_module(tmp_path / "pkg", "run", "dive.yaml", "-o", "x.h5", "-q", cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    err = " ".join(res.stderr.split())
    assert f"vehicle model 'glider': its rates raised AttributeError at {module}:{line}" in err, err
    assert "no attribute 'tan'" in err and "the math namespace m has " in err and "if_else" in err
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_pythons_math_on_a_symbol_names_the_model_the_line_and_the_namespace(tmp_path):
    module, line = broken(tmp_path, 'm.sin(s["theta"])', '__import__("math").sin(s["theta"])')
    res = auvsim_with_module(tmp_path / "pkg", "run", "dive.yaml", "-o", "x.h5", "-q", cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    err = " ".join(res.stderr.split())
    assert f"vehicle model 'glider': its rates raised TypeError at {module}:{line}" in err, err
    assert "use the math namespace m" in err and "Traceback" not in res.stderr, err
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_an_operation_the_generator_does_not_emit_names_the_model_and_the_operation(tmp_path):
    """A model that calls CasADi itself, past the math namespace, with an operation the code
    generator has no Python for (erfinv): refused before anything is written or compiled."""
    import auvsim
    from auvsim.core import registry
    from auvsim.core.errors import ScenarioError
    from auvsim.loop.system import check
    from auvsim.vehicle import VEHICLES, Quantity, VehicleModel, register

    def rates(m, p, s, command):
        import casadi

        return {"w": -s["w"] + casadi.erfinv(command), "q": -s["q"]}

    register(
        VehicleModel(
            "probe_erfinv",
            "probe",
            (Quantity("w", "m/s", ""), Quantity("q", "rad/s", "")),
            (Quantity("c", "rad", ""),),
            lambda file, base_dir=None: ({}, ""),
            ("test",),
            rates=rates,
        )
    )
    try:
        sc = auvsim.make_scenario(
            {
                "name": "op",
                "duration_s": 1,
                "vehicle": {"model": "probe_erfinv"},
                "initial": {"offset_m": 1},
                "controller": {"model": "lti", "weights": {"mode": "constant"}},
            }
        )
        with pytest.raises(ScenarioError) as exc:
            check(sc, tmp_path, "op.yaml")
    finally:
        del VEHICLES["probe_erfinv"]
        registry.changed()
    (problem,) = exc.value.problems
    assert problem.startswith(
        "op.yaml: vehicle: vehicle model 'probe_erfinv': its equations use CasADi's operation "
        "ERFINV, which auvsim's code generator does not emit"
    ), problem


def test_the_math_namespace_the_recipe_lists_is_the_one_rates_get(tmp_path):
    """The names of ``m`` the recipe lists are exactly those a model's ``rates`` receive."""
    from auvsim.vehicle import Quantity, VehicleModel
    from auvsim.vehicle.codegen import generate_source

    listed = re.search(r"- `m` is the math namespace: (.*?)\. \*\*No Python branch", recipe(), re.S).group(1)
    documented = set(re.findall(r"`m\.(\w+)", listed))
    seen = set()

    def rates(m, p, s, command):
        seen.update(n for n in dir(m) if not n.startswith("_"))
        return {"w": -s["w"] + command, "q": -s["q"]}

    model = VehicleModel(
        "probe_namespace",
        "probe",
        (Quantity("w", "m/s", ""), Quantity("q", "rad/s", "")),
        (Quantity("c", "rad", ""),),
        lambda file, base_dir=None: ({}, ""),
        ("test",),
        rates=rates,
    )
    # the generator's own tracing of the equations (Python source only: nothing compiled)
    assert "def euler_py(" in generate_source(model, {}, ("u",), "test", compiled=False)
    assert seen and documented == seen, documented ^ seen


def test_unknown_keys_of_scenario_files_name_the_key_they_resemble(tmp_path):
    """A real ``auvsim validate``, ``run`` and ``sweep``: scenario keys, the vehicle block's and the
    sweep section's misspellings are named with the known key; validate checks a sweep's file as
    ``auvsim sweep`` reads it; a sweep section given to a single run is said to be one (not "did
    you mean 'seed'")."""
    good = (EXAMPLE / "glider_dive.yaml").read_text().replace("duration_s: 60", "duration_s: 2")
    (tmp_path / "a.yaml").write_text(
        good.replace("duration_s:", "duraton_s:").replace("{model: glider}", "{modle: remus100}")
    )
    (tmp_path / "b.yaml").write_text(good.replace("glider", "remus100") + "sweep: {offset: '0:2:2'}\n")
    (tmp_path / "c.yaml").write_text(good.replace("glider", "remus100") + "sweep: {offsets: '0:2:2'}\n")
    env = env_without_paths()

    def run(*a):
        return subprocess.run(
            [sys.executable, "-m", "auvsim", *a],
            cwd=tmp_path,
            capture_output=True,  # noqa: E731
            text=True,
            env=env,
            stdin=subprocess.DEVNULL,
        )

    res = run("validate", "a.yaml", "b.yaml", "c.yaml")
    assert res.returncode == 2
    assert "a.yaml: duraton_s: unknown key; did you mean 'duration_s'?" in res.stderr, res.stderr
    assert "a.yaml: vehicle.modle: unknown key; did you mean 'model'?" in res.stderr, res.stderr
    assert "b.yaml: sweep.offset: unknown key; did you mean 'offsets'?" in res.stderr, res.stderr
    assert "b.yaml: sweep:" not in res.stderr and "c.yaml" not in res.stderr, res.stderr
    assert "c.yaml: valid scenario file" in res.stdout, res.stdout
    res = run("sweep", "b.yaml", "-o", "s.h5", "-q")
    assert res.returncode == 2 and "b.yaml: sweep.offset: unknown key; did you mean 'offsets'?" in res.stderr, (
        res.stderr
    )
    res = run("run", "c.yaml", "-o", "c.h5", "-q")
    assert res.returncode == 2, res.stdout + res.stderr
    assert "c.yaml: sweep: a section of auvsim sweep's scenario files" in res.stderr and "'seed'" not in res.stderr, (
        res.stderr
    )
