"""``auvsim cache info`` and ``auvsim cache clear``: where auvsim's caches live, how big they are,
and emptying them.

auvsim writes nothing under the installed package at run time: numba's cache of its kernels, the
generated vehicle modules, the trims' results and the chi-square quantiles live in the user's cache
directory (:mod:`auvsim.core.cachedir`: ``AUVSIM_CACHE_DIR``, else platformdirs' user cache
directory), each kind in a folder of its own
(:data:`KINDS`). ``clear`` removes those folders and nothing else: not the prebuilt kernels a wheel
ships (part of the install, read only), not a folder named by ``NUMBA_CACHE_DIR`` (numba's, shared
with other programs), which ``info`` lists too.
"""

from __future__ import annotations

import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

# the kinds of cached file under the cache root, each a folder (cachedir.cache_path(kind))
KINDS = {
    "kernels": "numba's cache of auvsim's compiled kernels",
    "models": "generated vehicle-model kernels",
    "trims": "the trims' results (a model's propeller speed at its cruise speed)",
    "quantiles": "chi-square quantiles (the EKF's gate, the NEES bands)",
}


@dataclass(frozen=True)
class Cache:
    name: str
    path: Path
    what: str
    clearable: bool

    def usage(self) -> tuple[int, int]:
        """(files, bytes) below :attr:`path` (0, 0 when it does not exist)."""
        files = size = 0
        for folder, _dirs, names in os.walk(self.path):
            for n in names:
                try:
                    size += os.lstat(os.path.join(folder, n)).st_size
                    files += 1
                except OSError:
                    pass
        return files, size


def caches() -> list[Cache]:
    """Every cache a run of auvsim reads or writes, the clearable ones first."""
    from ..core.cachedir import cache_root
    from ..core.jit import PREBUILT_DIR

    root = cache_root()
    found = [Cache(name, root / name, what, True) for name, what in KINDS.items()]
    found.append(Cache("prebuilt", PREBUILT_DIR, "kernels the wheel ships (part of the install; read only)", False))
    numba_dir = os.environ.get("NUMBA_CACHE_DIR")
    if numba_dir:
        found.append(
            Cache(
                "NUMBA_CACHE_DIR",
                Path(numba_dir),
                "numba's cache folder: auvsim's kernels go there while NUMBA_CACHE_DIR is set (not cleared by auvsim)",
                False,
            )
        )
    return found


def human(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError  # pragma: no cover


def info_lines() -> list[str]:
    """One line a cache: name, folder, size and file count, what it holds."""
    from ..core.cachedir import ENV, cache_root

    root = cache_root()
    source = f"{ENV}" if os.environ.get(ENV) else "the user cache directory"
    lines = [f"cache root: {root} ({source})"]
    for c in caches():
        files, size = c.usage()
        state = f"{files} files, {human(size)}" if c.path.exists() else "not there"
        lines.append(f"{c.name}: {c.path}: {state}: {c.what}")
    return lines


def clear() -> tuple[list[str], list[str]]:
    """Remove every clearable cache; (lines said, problems: a file that could not be removed)."""
    said, problems = [], []
    for c in caches():
        if not c.clearable or not c.path.exists():
            continue
        files, size = c.usage()

        def failed(_fn, path, exc):
            exc = exc[1] if isinstance(exc, tuple) else exc  # onerror's exc_info (3.11), onexc's exception
            problems.append(f"{path}: could not be removed ({getattr(exc, 'strerror', None) or exc})")

        if sys.version_info >= (3, 12):
            shutil.rmtree(c.path, onexc=failed)
        else:  # pragma: no cover - 3.11
            shutil.rmtree(c.path, onerror=failed)
        left, _ = c.usage()
        said.append(
            f"{c.name}: removed {files - left} files"
            + (f" of {files}" if left else f" ({human(size)})")
            + f" from {c.path}"
        )
    return said, problems
