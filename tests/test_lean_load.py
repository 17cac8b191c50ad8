"""Loading a cached kernel does not refresh numba's CPU target (:func:`auvsim.core.kernelcache.lean_load_overload`).

Real processes, as a run or a sweep worker starts: one that only loads kernels never imports numba's
lowering registries (nor, through them, ``scipy.linalg``) and gives the numbers of this process; one
that loads a cached kernel calling BLAS gets BLAS at the call, and compiles a new kernel after it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from small_scenario import SMALL

from auvsim.core.jit import COMPILED
from auvsim.loop.simulate import simulate
from auvsim.loop.system import build
from auvsim.scenario import scenario_from_dict

pytestmark = pytest.mark.skipif(not COMPILED, reason="numba is not installed or AUVSIM_NUMBA=0")

REGISTRIES = ("numba.np.arraymath", "numba.np.linalg", "scipy.linalg")
NOT_AT_A_RUN = (*REGISTRIES, "scipy.special")  # nor the chi-square quantiles' SciPy (auvsim.core.chi2)
SCENARIO = dict(SMALL, controller=dict(SMALL["controller"], model="ltv", weights={"mode": "state_dependent"}))


def _python(code: str, env=None) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, env=env, check=False
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_process_that_only_loads_kernels_imports_no_registry_and_gives_the_same_numbers():
    code = f"""
        import json, sys
        from auvsim.loop.simulate import simulate
        from auvsim.loop.system import build
        from auvsim.scenario import scenario_from_dict
        traj = simulate(build(scenario_from_dict({SCENARIO!r}, "lean.yaml")))
        print(json.dumps({{"beta": traj.beta_rad.tobytes().hex(), "estimate": traj.estimate.tobytes().hex(),
                           "loaded": [m for m in {NOT_AT_A_RUN!r} if m in sys.modules]}}))
    """
    _python(code)  # compiles what the suite's cache does not hold yet
    got = _python(code)
    assert got["loaded"] == [], got["loaded"]
    here = simulate(build(scenario_from_dict(SCENARIO, "lean.yaml")))
    assert got["beta"] == here.beta_rad.tobytes().hex()
    assert got["estimate"] == here.estimate.tobytes().hex()


def test_a_lean_load_calls_blas_and_compiles_after_it(tmp_path):
    """A kernel of numba's ``cache=True`` whose source lies under auvsim's cache root (as a generated
    vehicle module does) goes through auvsim's digested cache and its lean load."""
    root = tmp_path / "cache"
    (root / "mod").mkdir(parents=True)
    (root / "mod" / "matmul_kernel.py").write_text(
        "from numba import njit\n\n\n@njit(cache=True)\ndef product(a, b):\n    return a @ b\n", encoding="utf-8"
    )
    env = dict(os.environ, AUVSIM_CACHE_DIR=str(root))
    env.pop("NUMBA_CACHE_DIR", None)
    code = f"""
        import json, sys
        import numpy as np
        import auvsim.core.jit  # auvsim's guard of numba's cache
        sys.path.insert(0, {str(root / "mod")!r})
        import matmul_kernel
        a = np.arange(9.0).reshape(3, 3)
        before = [m for m in {REGISTRIES!r} if m in sys.modules]
        p = matmul_kernel.product(a, a)
        after_call = [m for m in {REGISTRIES!r} if m in sys.modules]
        from numba import njit
        doubled = njit(lambda x: 2.0 * np.sum(x))(a)
        print(json.dumps({{"product": p.tolist(), "doubled": doubled, "before": before, "after_call": after_call,
                           "hits": matmul_kernel.product.stats.cache_hits.most_common(1) != [],
                           "after_compile": [m for m in {REGISTRIES!r} if m in sys.modules]}}))
    """
    first = _python(code, env)
    assert not first["hits"]  # compiled, and written with its digests
    assert list((root / "mod").rglob("*.nbi.sha256")) and list((root / "mod").rglob("*.nbc.sha256"))
    second = _python(code, env)
    a = np.arange(9.0).reshape(3, 3)
    assert second["hits"]
    assert second["product"] == first["product"] == (a @ a).tolist()
    assert second["before"] == [], second
    # BLAS at the call (numba's C helper imports it), still no lowering registry
    assert "scipy.linalg" in second["after_call"] and "numba.np.arraymath" not in second["after_call"], second
    assert second["doubled"] == 72.0 and "numba.np.arraymath" in second["after_compile"]  # a compile refreshes
