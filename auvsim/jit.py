"""The one switch between compiled and interpreted kernels.

Every hot-loop function of auvsim is plain Python on scalars and NumPy arrays,
decorated with :func:`kernel`. When numba is installed (and ``AUVSIM_NUMBA`` is
not ``0``) the function is compiled (``nogil``; no fastmath, so IEEE semantics
and the order of operations are kept) and cached on disk; otherwise it runs as
written (the pure-Python path). Tests check that both give the same numbers.

Kernels of one domain call kernels of another (the plant's RK4 calls the
vehicle's equations). numba's own cache checks only the file of the function it
compiled, so an edited equation in another file would leave a stale compiled
caller behind. auvsim's kernels are therefore cached under one stamp: the hash
of every source file that defines a kernel; any edit recompiles them all.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _package_stamp() -> str:
    """SHA-256 over every auvsim source file that defines a kernel."""
    h = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        data = path.read_bytes()
        if b"@kernel" in data:
            h.update(str(path.relative_to(_PACKAGE)).encode())
            h.update(data)
    return h.hexdigest()


def _cache_class():
    """numba's function cache with every locator stamped by :func:`_package_stamp`
    (None if numba's caching internals are not the ones this was written for)."""
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover
        return None
    stamp = _package_stamp()
    names = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")
    if not all(hasattr(caching, n) for n in names + ("CompileResultCacheImpl", "FunctionCache")):
        return None  # pragma: no cover
    locators = [type(f"Stamped{n}", (getattr(caching, n),), {"get_source_stamp": lambda self: stamp})
                for n in names]
    impl = type("StampedCacheImpl", (caching.CompileResultCacheImpl,), {"_locator_classes": locators})
    return type("StampedFunctionCache", (caching.FunctionCache,), {"_impl_class": impl})


try:  # pragma: no cover - exercised in both states by the test suite
    if os.environ.get("AUVSIM_NUMBA", "1") == "0":
        raise ImportError
    import numba

    _CACHE = _cache_class()

    def kernel(fn):
        """Compile ``fn`` with numba, cached on disk under the package stamp."""
        if _CACHE is None:  # pragma: no cover
            return numba.njit(cache=True, nogil=True)(fn)
        disp = numba.njit(nogil=True)(fn)
        disp._cache = _CACHE(disp.py_func)
        return disp

    COMPILED = True
except ImportError:  # pragma: no cover
    def kernel(fn):
        """numba is not available: ``fn`` runs as written."""
        return fn

    COMPILED = False


def python_of(fn):
    """The plain Python function behind a kernel (itself when nothing is compiled)."""
    return getattr(fn, "py_func", fn)
