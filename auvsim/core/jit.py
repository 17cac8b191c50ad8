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
of every source file of the layers a kernel can read (:data:`KERNEL_PACKAGES`); any edit
recompiles them all.

A wheel built by ``pip install .`` carries its kernels compiled for a generic CPU of
the build machine's architecture (:mod:`auvsim.app.prebuild`, run by the build backend in
``_build/``) in ``auvsim/_kernel_cache``. Numba's own cache is looked up first (a
version for this very CPU); where it has none, the prebuilt version is loaded if it
was made under the same stamp, by the same numba and Python, for the same target
triple. Anything else compiles as before, into numba's cache of auvsim's kernels, which lives in
the user's cache directory (``cache_path("kernels")`` of :mod:`auvsim.core.cachedir`;
``NUMBA_CACHE_DIR`` where set), never under the installed package. Every cache file, written or
shipped, carries a sha256 digest checked before numba reads it (:mod:`auvsim.core.kernelcache`).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import os
from pathlib import Path

import numpy as np

_PACKAGE = Path(__file__).resolve().parent.parent  # the auvsim package


# the packages whose sources a kernel can read (kernels, the constants they freeze: state indices,
# slot tables built by :func:`slot_index` from declarations such as auvsim.loop.records)
KERNEL_PACKAGES = ("core", "vehicle", "seafloor", "estimation", "mpc", "world", "loop")


@functools.lru_cache(maxsize=1)
def _package_stamp() -> str:
    """SHA-256 over every source file of :data:`KERNEL_PACKAGES`: any edit there recompiles
    every kernel (a kernel freezes the globals it reads, wherever they are defined), and makes
    every kept trim stale (:mod:`auvsim.vehicle.trimcache`). Read once per process."""
    h = hashlib.sha256()
    for path in sorted(p for pkg in KERNEL_PACKAGES for p in (_PACKAGE / pkg).rglob("*.py")):
        h.update(str(path.relative_to(_PACKAGE)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


# the prebuilt kernels of an installed wheel (auvsim.app.prebuild writes them; AUVSIM_PREBUILT_DIR: another)
PREBUILT_DIR = Path(os.environ.get("AUVSIM_PREBUILT_DIR") or _PACKAGE / "_kernel_cache")
# set by auvsim.app.prebuild in the process that compiles into a new prebuilt folder
_PREBUILD_INTO = os.environ.get("AUVSIM_PREBUILD_INTO")
PORTABLE_CPU = ("generic", "")  # numba's (CPU name, features) of a prebuilt kernel


def portable_magic(magic: tuple) -> tuple:
    """numba's codegen ``magic_tuple`` (target triple, CPU name, CPU features) of a kernel compiled
    for a generic CPU of the same target triple as ``magic``."""
    return (magic[0],) + PORTABLE_CPU


def _cache_dir_of(root: Path, py_file: str) -> str | None:
    """The folder below ``root`` for the kernels of source file ``py_file`` (its folder's path
    in the package, so that a prebuilt folder is the same wherever the package lies); None for
    a file outside the package."""
    folder = Path(py_file).resolve().parent
    return str(root / folder.relative_to(_PACKAGE)) if folder.is_relative_to(_PACKAGE) else None


def _cache_class():
    """numba's function cache with every locator stamped by :func:`_package_stamp`, which falls
    back to the prebuilt kernels of :data:`PREBUILT_DIR` (None if numba's caching internals are
    not the ones this was written for). The kernels of the package are cached in the user's cache
    directory (``cache_path("kernels")``, laid out as the package), never beside their sources
    under site-packages; ``NUMBA_CACHE_DIR``, where set, still comes first. Every file it writes or
    reads carries a sha256 digest (:mod:`auvsim.core.kernelcache`)."""
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover
        return None
    from .kernelcache import digested_file_class, install_guard, lean_load_fits, lean_load_overload, loading_guarded

    stamp = _package_stamp()
    names = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")
    needed = names + ("CompileResultCacheImpl", "FunctionCache", "IndexDataCacheFile", "_CacheLocator")
    if not all(hasattr(caching, n) for n in needed):
        return None  # pragma: no cover
    install_guard()  # numba's cache=True under auvsim's cache root: digested too
    stamped = {n: type(f"Stamped{n}", (getattr(caching, n),), {"get_source_stamp": lambda self: stamp}) for n in names}
    user_kernels = _folder_locator(caching, lambda: _user_kernel_root(), stamp)
    # a file of the package: never beside it (in-tree), but in the user cache, or numba's user-wide one

    class OutOfPackageInTreeLocator(stamped["InTreeCacheLocator"]):
        @classmethod
        def from_function(cls, py_func, py_file):
            return None if _cache_dir_of(_PACKAGE, py_file) else super().from_function(py_func, py_file)

    in_tree = OutOfPackageInTreeLocator
    locators = [stamped["UserProvidedCacheLocator"], user_kernels, in_tree, stamped["UserWideCacheLocator"]]
    if _PREBUILD_INTO:  # auvsim's kernels into the new prebuilt folder (any other: as usual)
        locators.insert(0, _folder_locator(caching, lambda: Path(_PREBUILD_INTO), stamp))
    impl = type("StampedCacheImpl", (caching.CompileResultCacheImpl,), {"_locator_classes": locators})
    digested = digested_file_class(caching)
    prebuilt_file = type("PrebuiltCacheFile", (digested,), {"writable": False})
    lean = lean_load_fits(caching)

    class StampedFunctionCache(caching.FunctionCache):
        _impl_class = impl

        def __init__(self, py_func):
            super().__init__(py_func)
            self._cache_file = digested(self._cache_path, self._impl.filename_base, stamp)
            folder = None if _PREBUILD_INTO else _cache_dir_of(PREBUILT_DIR, inspect.getfile(py_func))
            self.prebuilt = None if folder is None else prebuilt_file(folder, self._impl.filename_base, stamp)

        def load_overload(self, sig, target_context):
            if lean:  # no refresh of numba's target: loading needs only its runtime (kernelcache)
                return lean_load_overload(self, sig, target_context)
            return super().load_overload(sig, target_context)  # pragma: no cover - another numba

        def _load_overload(self, sig, target_context):
            data = loading_guarded(
                lambda: super(StampedFunctionCache, self)._load_overload(sig, target_context), self._cache_file
            )
            if data is not None or not self._enabled or self.prebuilt is None:
                return data
            key = self._index_key(sig, target_context.codegen())
            try:
                payload = self.prebuilt.load((key[0], portable_magic(key[1]), key[2]))
                return None if payload is None else self._impl.rebuild(target_context, payload)
            except Exception:  # a prebuilt file that cannot be read: compile, as without one
                return None

    return StampedFunctionCache


def _user_kernel_root() -> Path:
    """Where numba's cache of auvsim's kernels lives: ``cache_path("kernels")`` of the user cache."""
    from .cachedir import cache_path

    return cache_path("kernels")


def _folder_locator(caching, root_of, stamp: str):
    """A locator that puts every kernel of the package below the folder ``root_of()`` (the layout of
    :func:`_cache_dir_of`), for the prebuilt folder and for the user cache; None (numba's next
    locator) for a file outside the package or a folder that cannot be written."""

    class FolderLocator(caching._CacheLocator):
        def __init__(self, py_func, py_file, path):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = path

        def get_cache_path(self):
            return self._cache_path

        def get_source_stamp(self):
            return stamp

        def get_disambiguator(self):
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            if _cache_dir_of(_PACKAGE, py_file) is None:
                return None  # not one of auvsim's kernels: numba's next locator
            try:
                self = cls(py_func, py_file, _cache_dir_of(root_of(), py_file))
                self.ensure_cache_path()
            except OSError:
                return None
            return self

    return FolderLocator


try:  # pragma: no cover - exercised in both states by the test suite
    if os.environ.get("AUVSIM_NUMBA", "1") == "0":
        raise ImportError
    import numba

    _CACHE = _cache_class()

    def kernel(fn=None, *, inline: bool = False):
        """Compile ``fn`` with numba, cached on disk under the package stamp. ``@kernel(inline=True)``:
        inlined into its compiled callers (numba's ``inline="always"``; small kernels called in
        loops, where a call's cost is that of the work: the arithmetic is the same)."""
        if fn is None:
            return lambda f: kernel(f, inline=inline)
        opts = {"inline": "always"} if inline else {}
        if _CACHE is None:  # pragma: no cover
            return numba.njit(cache=True, nogil=True, **opts)(fn)
        disp = numba.njit(nogil=True, **opts)(fn)
        disp._cache = _CACHE(disp.py_func)
        return disp

    COMPILED = True
except ImportError:  # pragma: no cover

    def kernel(fn=None, *, inline: bool = False):
        """numba is not available: ``fn`` runs as written."""
        return (lambda f: f) if fn is None else fn

    COMPILED = False


def cache_is_warm(fn) -> bool | None:
    """Whether the kernel ``fn`` is compiled in this process or has a version for this machine
    in its disk cache under the package stamp (so its next call does not compile); ``None``
    where this cannot be known (pure Python, or numba's caching internals differ)."""
    cache = getattr(fn, "_cache", None)
    if not COMPILED or cache is None:
        return None
    if fn.signatures:
        return True
    try:
        from numba.core.registry import cpu_target

        magic = cpu_target.target_context.codegen().magic_tuple()
        index = cache._cache_file._load_index()  # {} when the file is missing or its stamp differs
    except Exception:  # pragma: no cover - another numba's internals
        return None
    if any(key[1] == magic for key in index):
        return True
    prebuilt = getattr(cache, "prebuilt", None)
    try:  # the prebuilt kernels ({} when missing, of another stamp or another numba), and readable
        names = (
            []
            if prebuilt is None
            else [name for key, name in prebuilt._load_index().items() if key[1] == portable_magic(magic)]
        )
        return bool(names) and all(prebuilt._load_data(name) is not None for name in names)
    except Exception:  # a prebuilt file that cannot be read is not used
        return False


def python_of(fn):
    """The plain Python function behind a kernel (itself when nothing is compiled)."""
    return getattr(fn, "py_func", fn)


class Arena:
    """Named float64 arrays that are views of one buffer, so that one kernel argument carries
    them all (numba's per-call cost grows with the number of array arguments).

    ``Arena({"x": (6,), "H": ((31, 31), "F")})``: name -> shape, or (shape, "F") for Fortran
    order. ``arena["x"]`` is the array; :attr:`buf` the buffer; :meth:`slots` the (k, 4) table
    ``(start, d0, d1, d2)`` of chosen names for :func:`view1` .. :func:`view3`."""

    def __init__(self, layout: dict):
        spec = {}
        start = 0
        for name, s in layout.items():
            shape, order = (s[0], s[1]) if len(s) == 2 and isinstance(s[1], str) else (s, "C")
            shape = tuple(int(d) for d in shape)
            size = int(np.prod(shape)) if shape else 1
            spec[name] = (start, shape, order)
            start += size
        self.buf = np.zeros(max(start, 1))
        self._spec = spec
        self._arrays = {}
        for name, (s, shape, order) in spec.items():
            flat = self.buf[s : s + (int(np.prod(shape)) if shape else 1)]
            self._arrays[name] = flat.reshape(shape[::-1]).T if order == "F" else flat.reshape(shape)

    def __getitem__(self, name: str):
        return self._arrays[name]

    def span(self, first: str, last: str):
        """One 1-d view over the slots ``first`` .. ``last`` (in layout order), back to back."""
        s0 = self._spec[first][0]
        s1, shape, _ = self._spec[last]
        size = 1
        for d in shape:
            size *= d
        return self.buf[s0 : s1 + size]

    def slots(self, names) -> np.ndarray:
        """The (len(names), 4) int64 table ``(start, d0, d1, d2)`` of ``names`` (missing dims 1)."""
        out = np.ones((len(names), 4), dtype=np.int64)
        for i, name in enumerate(names):
            s, shape, _ = self._spec[name]
            out[i, 0] = s
            out[i, 1 : 1 + len(shape)] = shape
        return out


def slot_index(name: str, names):
    """The positions of ``names`` in a slot table (:meth:`Arena.slots`) as a named tuple of ints,
    ``S.cov == names.index("cov")``: compiled code freezes it as constants (``view2(buf, slots,
    S.cov)``), so no index is kept in step with a list of names by hand."""
    import collections

    return collections.namedtuple(name, tuple(names))(*range(len(names)))


@kernel(inline=True)
def unsigned(i):
    """The index ``i`` (>= 0) as an unsigned integer: numba then emits no negative-index wrap-around
    for it, and LLVM can vectorise an elementwise loop (the arithmetic is unchanged)."""
    return np.uint64(i)


@kernel(inline=True)
def view1(buf, slots, i):
    """The 1-d array of slot ``i`` of an :class:`Arena`."""
    s = slots[i, 0]
    return buf[s : s + slots[i, 1]]


@kernel(inline=True)
def view2(buf, slots, i):
    """The 2-d (C order) array of slot ``i`` of an :class:`Arena`."""
    s = slots[i, 0]
    return buf[s : s + slots[i, 1] * slots[i, 2]].reshape((slots[i, 1], slots[i, 2]))


@kernel(inline=True)
def view2f(buf, slots, i):
    """The 2-d (Fortran order) array of slot ``i`` of an :class:`Arena`."""
    s = slots[i, 0]
    return buf[s : s + slots[i, 1] * slots[i, 2]].reshape((slots[i, 2], slots[i, 1])).T


@kernel(inline=True)
def view3(buf, slots, i):
    """The 3-d (C order) array of slot ``i`` of an :class:`Arena`."""
    s = slots[i, 0]
    return buf[s : s + slots[i, 1] * slots[i, 2] * slots[i, 3]].reshape((slots[i, 1], slots[i, 2], slots[i, 3]))
