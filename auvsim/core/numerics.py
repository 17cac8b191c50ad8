"""The numerics platform: which compiled code paths of auvsim's libraries decide the last bits.

auvsim's own kernels keep IEEE semantics and the order of operations (no fastmath, no
contraction into fused multiply-adds), so their bits should not depend on the CPU (not measured
across CPUs). Three of the libraries it calls pick a code path by the CPU at load time, and the
paths round differently (measured on the paper scenarios: the same
code and seed gave datasets that differ in the last bits, summary figures within 6.3e-13
relative, between an AVX-512 and an AVX2 machine):

* PIQP loads ``piqp_python_avx512``, ``piqp_python_avx2`` or the generic ``piqp_python``
  (Eigen vectorised for that instruction set);
* NumPy's OpenBLAS picks a kernel set by CPU model (``OPENBLAS_CORETYPE`` overrides it:
  ``Prescott`` changes the LTI runs' bits, whose set-up multiplies matrices);
* NumPy's own loops are dispatched by SIMD level.

:func:`platform` names all three. Results are bit-identical for the same scenario, seed and
platform; across platforms they agree to rounding. Every results file records it
(``numerics_platform``), and the golden test compares bit for bit against a recording of the
same platform.
"""

from __future__ import annotations

import functools
import platform as _platform
import sys
from pathlib import Path

_PIQP_MODULES = ("piqp_python_avx512", "piqp_python_avx2", "piqp_python")
_CORENAME_SYMBOLS = (
    "scipy_openblas_get_corename64_",
    "scipy_openblas_get_corename",
    "openblas_get_corename64_",
    "openblas_get_corename",
)
_SIMD_LEVELS = ("AVX512_SPR", "AVX512_ICL", "AVX512_SKX", "AVX512F", "AVX2", "AVX", "SSE42", "ASIMD", "VSX")


def piqp_module() -> str:
    """The compiled PIQP module this process loaded (``"unknown"`` if none of the known names)."""
    import piqp  # noqa: F401  (loads its module)

    for name in _PIQP_MODULES:
        if f"piqp.{name}" in sys.modules:
            return name
    return "unknown"


def openblas_core() -> str:
    """The kernel set NumPy's bundled OpenBLAS chose (``"unknown"`` if it cannot be asked)."""
    import ctypes

    import numpy as np

    libs = Path(np.__file__).resolve().parent.parent / "numpy.libs"
    for path in sorted(libs.glob("*openblas*")) if libs.is_dir() else []:
        try:
            lib = ctypes.CDLL(str(path))
        except OSError:
            continue
        for sym in _CORENAME_SYMBOLS:
            fn = getattr(lib, sym, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                name = fn()
                return name.decode() if name else "unknown"
    return "unknown"


def numpy_simd() -> str:
    """The highest SIMD level NumPy dispatches to on this CPU."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as feats
    except ImportError:  # numpy < 2
        try:
            from numpy.core._multiarray_umath import __cpu_features__ as feats
        except ImportError:
            return "unknown"
    return next((lvl for lvl in _SIMD_LEVELS if feats.get(lvl)), "baseline")


@functools.lru_cache(maxsize=1)
def platform() -> str:
    """One line naming the code paths that decide the last bits of a run, e.g.
    ``"x86_64; PIQP piqp_python_avx2; OpenBLAS Haswell; NumPy AVX2"``."""
    return f"{_platform.machine()}; PIQP {piqp_module()}; OpenBLAS {openblas_core()}; NumPy {numpy_simd()}"
