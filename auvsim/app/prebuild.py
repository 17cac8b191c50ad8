"""Compile auvsim's kernels once, for a generic CPU, into the folder an installed wheel carries.

    python -m auvsim.app.prebuild [DEST]        # default: auvsim/_kernel_cache beside this file

The wheel build (the backend in ``_build/``, which ``pip install .`` uses) runs this, so the first
``auvsim run`` after an install loads its kernels instead of compiling them for about a minute.
The kernels are compiled for numba's ``generic`` CPU of the build machine's target triple
(``NUMBA_CPU_NAME=generic``: SSE2 on x86-64), so that they fit any CPU of that architecture;
:mod:`auvsim.core.jit` loads them where numba's own cache has no version for the CPU it runs on, and
only if the package stamp, the numba version, the Python version and the target triple match.
Measured on a 2-core AMD EPYC (AVX2): the whole control step within 2 % of kernels compiled for
that CPU, and bit-identical results (docs/performance.md).

What is compiled: short closed loops (two control periods) of every part the scenario can choose
(:data:`CASES`): LTI and LTV, both weights, one and two linearisations, both linearisation
points, the EKF with both discretisations and the truth estimator, every sea-floor model, with
and without state bounds and extra sensors. A kernel or signature that none of them reaches
compiles on first use, as without a prebuilt folder.

The folder is written beside ``DEST`` under a temporary name and renamed when complete, so an
interrupted build leaves the old folder or none, never half of one. A folder made under the same
stamp, numba and Python is kept as it is (a rebuild of an unchanged package compiles nothing).
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..core.jit import _PACKAGE, _package_stamp

DEFAULT_DEST = _PACKAGE / "_kernel_cache"
MANIFEST = "manifest.json"

BASE = {
    "name": "prebuild",
    "duration_s": 0.4,
    "dt_s": 0.2,
    "seed": 1,
    "initial": {"offset_m": 5.0},
    "controller": {"model": "lti", "horizon_steps": 10, "weights": {"mode": "constant"}},
}
# each a set of dotted keys over BASE; together they reach every kernel a scenario can choose
CASES = [
    {},
    {"controller.weights.mode": "state_dependent"},
    {"controller.model": "ltv"},
    {"controller.model": "ltv", "controller.weights.mode": "state_dependent"},
    {"controller.model": "ltv", "controller.sqp_iterations": 2},
    {"controller.model": "ltv", "controller.ltv": {"linearise_about": "shifted_tail"}},
    {"controller.state_bounds": {"pitch_max_rad": 0.8, "altitude_min_m": 20}},
    {"controller.model": "ltv", "controller.state_bounds": {"pitch_max_rad": 0.8, "altitude_min_m": 20}},
    {"estimator.kind": "truth"},
    {"estimator.kind": "truth", "controller.model": "ltv"},
    {"estimator.discretisation": "rk4"},
    {"seafloor": {"model": "flat"}},
    {"seafloor": {"model": "profile", "sinusoid": {"amplitude_m": 5, "wavelength_m": 300}}},
    {"sensors": {"altitude": {"std_m": 0.05}, "pitch": {"std_rad": 0.01}}},
]


def scenario_data(changes: dict) -> dict:
    """:data:`BASE` with the dotted keys of ``changes`` set (:func:`auvsim.scenario.set_dotted`)."""
    from ..scenario import set_dotted

    data = copy.deepcopy(BASE)
    for dotted, value in changes.items():
        set_dotted(data, dotted, copy.deepcopy(value))
    return data


def _identity() -> dict:
    """What a prebuilt folder must have been made under to serve this package and interpreter."""
    import numba

    return {
        "stamp": _package_stamp(),
        "numba": numba.__version__,
        "python": f"py{sys.version_info[0]}{sys.version_info[1]}{getattr(sys, 'abiflags', '')}",
    }


def is_current(dest: Path) -> bool:
    """Whether ``dest`` holds a complete prebuilt folder of this package, numba and Python."""
    try:
        manifest = json.loads((dest / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(manifest, dict) and all(manifest.get(k) == v for k, v in _identity().items())


def _compile_all() -> None:
    """In the child process (``AUVSIM_PREBUILD_INTO`` and ``NUMBA_CPU_NAME=generic`` set): run every
    case of :data:`CASES`, which compiles each kernel it reaches into the new folder."""
    from numba.core import config

    from ..core.jit import COMPILED
    from ..loop.simulate import simulate
    from ..loop.system import build
    from ..scenario import scenario_from_dict

    if not COMPILED or str(config.CPU_NAME).lower() != "generic":
        raise SystemExit("auvsim.app.prebuild: the child must run with numba and NUMBA_CPU_NAME=generic")
    for changes in CASES:
        sc = scenario_from_dict(scenario_data(changes), f"auvsim.app.prebuild case {changes}")
        simulate(build(sc))


def build_prebuilt(dest: Path = DEFAULT_DEST, log=print) -> Path:
    """Compile the kernels into ``dest`` (kept if already current); returns ``dest``."""
    dest = Path(dest)
    if is_current(dest):
        log(f"auvsim.app.prebuild: {dest} is current")
        return dest
    t0 = time.perf_counter()
    tmp = dest.with_name(f".{dest.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    env = {
        k: v
        for k, v in os.environ.items()
        if k
        not in ("AUVSIM_NUMBA", "NUMBA_DISABLE_JIT", "NUMBA_CACHE_DIR", "NUMBA_CPU_FEATURES", "AUVSIM_PREBUILT_DIR")
    }
    # the generated vehicle modules the cases compile go to a cache of the child's own, removed after:
    # the build writes nothing into the builder's user cache
    scratch = tempfile.mkdtemp(prefix="auvsim-prebuild-cache-")
    env.update(
        NUMBA_CPU_NAME="generic",
        AUVSIM_PREBUILD_INTO=str(tmp),
        AUVSIM_CACHE_DIR=scratch,
        PYTHONPATH=os.pathsep.join([str(_PACKAGE.parent)] + [p for p in [env.get("PYTHONPATH")] if p]),
    )
    try:
        subprocess.run(
            [sys.executable, "-c", "from auvsim.app.prebuild import _compile_all; _compile_all()"],
            env=env,
            check=True,
            stdin=subprocess.DEVNULL,
        )
        n = len(list(tmp.rglob("*.nbi")))
        if n == 0:
            raise RuntimeError("auvsim.app.prebuild: no kernel was compiled")
        (tmp / MANIFEST).write_text(
            json.dumps(dict(_identity(), cpu="generic", kernels=n), indent=1) + "\n", encoding="utf-8"
        )
        old = dest.with_name(f".{dest.name}.old-{os.getpid()}")
        if dest.exists():
            dest.rename(old)
        tmp.rename(dest)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(scratch, ignore_errors=True)
    log(f"auvsim.app.prebuild: {n} kernels compiled for a generic CPU into {dest} in {time.perf_counter() - t0:.0f} s")
    return dest


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) > 1 or any(a.startswith("-") for a in args):
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    build_prebuilt(Path(args[0]) if args else DEFAULT_DEST)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
