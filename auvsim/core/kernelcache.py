"""A compile cache that cannot crash a run: a sha256 digest beside every numba cache file auvsim
writes or ships, checked before numba reads a byte of the file.

numba unpickles its index (``.nbi``) and hands the machine code of its data files (``.nbc``) to
LLVM without a check of its own: 64 bytes overwritten in the middle of an ``.nbc`` (a bad disk
block, a half-synced network home) abort the process in LLVM (exit 134) or in the loaded code
(exit 139). So every index and data file written through :func:`digested_file_class` gets a file
``NAME.sha256`` beside it, written after the file and atomically (a temporary name, then
``os.replace``), in the format of ``sha256sum`` (``HEX  NAME``) followed by a line naming the numba
and llvmlite that wrote it. Before a file is read its bytes are hashed; a file with no digest (a
foreign file, one of an older auvsim), another numba's or llvmlite's, or whose bytes do not match
(truncated, overwritten, emptied) is removed with its digest, one line on stderr names it, and numba
compiles the kernel again and writes a fresh file. A prebuilt folder (shipped in the wheel, under
the installed package) is only read: a bad file there is passed over, never removed.

Two processes that compile the same kernel at once (the workers of a sweep) each replace the file
and then its digest; a reader between the two sees a mismatch for an instant, so a mismatch is read
again after a short pause, twice (0.05 s, then 0.25 s), before the file is taken for damaged.

What is checked: every cache file of :func:`auvsim.core.jit.kernel` (wherever it lies), and every
numba cache file under auvsim's cache root (:func:`auvsim.core.cachedir.cache_root`), whatever
compiled it: :func:`install_guard` makes numba's ``cache=True`` (``njit`` and ``cfunc``) use
:func:`guarded_cache_class`, which checks the files of a cache under that root, or of a function
whose source lies under it (the generated vehicle modules of ``cache_path("models")``, whose numba
cache lies beside them, or under ``NUMBA_CACHE_DIR`` where that is set), and leaves every other
numba cache of the process as numba has it. The generated modules themselves are digested the
same way (:mod:`auvsim.vehicle.codegen`). A digest names its file, so a cache file copied
over another with its own digest is refused too.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import io
import os
import pickle
import sys
import time
from pathlib import Path

SUFFIX = ".sha256"
_RETRY_PAUSES_S = (0.05, 0.25)  # a mismatch is read again after each pause (a writer between file and digest)
_REPORTED: set = set()


def identity() -> str:
    """The compilers a cache file is valid for (written in its digest file, checked on load)."""
    try:
        import llvmlite
        import numba
    except ImportError:  # pure Python (a generated vehicle module is digested all the same)
        return "numba none"
    return f"numba {numba.__version__} llvmlite {llvmlite.__version__}"


def digest_path(path) -> Path:
    return Path(f"{os.fspath(path)}{SUFFIX}")


def write_digest(path, hexdigest: str) -> None:
    """``NAME.sha256`` beside ``path``: a temporary file, then ``os.replace`` (never half a digest)."""
    target = digest_path(path)
    tmp = target.with_name(f".{target.name}.tmp-{os.getpid()}-{id(target)}")
    try:
        tmp.write_text(f"{hexdigest}  {Path(path).name}\n# {identity()}\n", encoding="ascii")
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def mismatch(path, data: bytes) -> str | None:
    """Why the bytes ``data`` of the cache file ``path`` must not be loaded; None if they may."""
    try:
        lines = digest_path(path).read_text(encoding="ascii").splitlines()
    except FileNotFoundError:
        return "it has no digest"
    except (OSError, ValueError):
        return "its digest cannot be read"
    if len(lines) < 2 or not lines[0].strip():
        return "its digest file is damaged"
    if lines[1].removeprefix("# ").strip() != identity():
        return f"it was written by {lines[1].removeprefix('# ').strip() or 'another compiler'}, not {identity()}"
    fields = lines[0].split(maxsplit=1)
    if len(fields) != 2 or fields[1].strip() != Path(path).name:
        return f"its digest is of another file ({fields[-1].strip()})"  # a foreign file copied in with its digest
    if fields[0] != hashlib.sha256(data).hexdigest():
        return "its bytes do not match its sha256 digest"
    return None


def write_with_digest(path, data: bytes) -> None:
    """``data`` into the cache file ``path`` (a temporary name, then ``os.replace``), then its digest
    (:func:`write_digest`)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    write_digest(path, hashlib.sha256(data).hexdigest())


def read_verified(path, *, writable: bool = True, what: str | None = None) -> bytes | None:
    """The bytes of the cache file ``path`` if its digest holds; None if it is missing, or if it does
    not hold: then the file is removed with its digest (``writable``; else passed over) and one line
    on stderr names it (and ``what`` happens instead, for a file that is not a kernel's)."""
    for pause in (*_RETRY_PAUSES_S, None):
        try:
            data = Path(path).read_bytes()
        except FileNotFoundError:
            return None
        except OSError as exc:
            reject(path, f"it cannot be read ({exc.strerror or type(exc).__name__})", writable=writable, what=what)
            return None
        reason = mismatch(path, data)
        if reason is None:
            return data
        if pause is not None:
            time.sleep(pause)  # a writer between the file and its digest: read again
    reject(path, reason, writable=writable, what=what)
    return None


def reject(path, reason: str, *, writable: bool = True, what: str | None = None) -> None:
    """Remove a cache file that must not be loaded (and its digest), with one line on stderr saying
    ``what`` happens instead (a kernel's, by default: it is compiled again)."""
    path = Path(path)
    if writable:
        for f in (path, digest_path(path)):
            with contextlib.suppress(OSError):
                f.unlink()
    if path in _REPORTED:
        return
    _REPORTED.add(path)
    if what is not None:
        kind, what = "cache file", ("removed; " if writable else "passed over; ") + what
    else:
        kind = "compiled-kernel cache file"
        what = "removed; the kernel is compiled again" if writable else "passed over; the kernel is compiled"
    with contextlib.suppress(OSError, ValueError):
        print(f"auvsim: {kind} {path}: {reason}; {what}", file=sys.stderr, flush=True)


def recalled_record(path: Path, fmt: str, decode, *, what: str, reason: str):
    """``decode(record)`` of the JSON record at ``path`` (format ``fmt``, its ``key`` the file's
    stem: the records of :mod:`auvsim.vehicle.trimcache` and :mod:`auvsim.core.chi2`), or None: no
    record, a damaged one (:func:`read_verified`), or one that is not of this format and key or that
    ``decode`` cannot read, which is removed with one line naming ``reason`` and ``what`` happens."""
    import json

    data = read_verified(path, what=what)
    if data is None:
        return None
    try:
        rec = json.loads(data.decode("utf-8"))
        if rec["format"] != fmt or rec["key"] != path.stem:
            raise ValueError("another record")
        return decode(rec)
    except (ValueError, TypeError, KeyError, AttributeError, UnicodeDecodeError):
        reject(path, reason, what=what)
        return None


def remember_record(path: Path, fmt: str, **fields) -> None:
    """Write the JSON record ``fields`` of format ``fmt`` keyed by ``path``'s stem, with its digest
    (read back by :func:`recalled_record`)."""
    import json

    record = {"format": fmt, "key": path.stem, **fields}
    write_with_digest(path, (json.dumps(record, sort_keys=True) + "\n").encode("ascii"))


class _Hashing:
    """A file object that hashes what is written through it."""

    def __init__(self, f, h):
        self._f, self._h = f, h

    def write(self, b):
        self._h.update(b)
        return self._f.write(b)


def digested_file_class(caching):
    """numba's ``IndexDataCacheFile`` whose every file carries a digest (module docstring)."""

    class DigestedCacheFile(caching.IndexDataCacheFile):
        writable = True  # False for a prebuilt folder: read only

        @contextlib.contextmanager
        def _open_for_write(self, filepath):
            h = hashlib.sha256()
            with super()._open_for_write(filepath) as f:
                yield _Hashing(f, h)
            write_digest(filepath, h.hexdigest())  # after the file, as the file was: atomically

        def _load_index(self):
            data = read_verified(self._index_path, writable=self.writable)
            if data is None:
                return {}
            with io.BytesIO(data) as f:
                version = pickle.load(f)
                rest = f.read()
            if version != self._version:
                return {}
            stamp, overloads = pickle.loads(rest)
            return overloads if stamp == self._source_stamp else {}

        def _load_data(self, name):
            data = read_verified(self._data_path(name), writable=self.writable)
            return None if data is None else pickle.loads(data)

    return DigestedCacheFile


def loading_guarded(load, cache_file, exc_types=(Exception,)):
    """``load()``, where an exception of numba's unpickling (a file whose digest held but that still
    cannot be read) removes the index with one line, and the kernel compiles (None)."""
    try:
        return load()
    except exc_types as exc:  # noqa: BLE001 - whatever numba's unpickling meets
        index = getattr(cache_file, "_index_path", None)
        if index:
            reject(index, f"it cannot be loaded ({type(exc).__name__})", writable=getattr(cache_file, "writable", True))
        return None


def lean_load_overload(cache, sig, target_context):
    """numba's ``Cache.load_overload`` less its ``target_context.refresh()``: the load of a cached
    kernel that auvsim's caches do (:func:`guarded_cache_class` for a digested file, and the
    kernels of :mod:`auvsim.core.jit`).

    numba refreshes its CPU target before every load from a cache: it imports and installs every
    lowering registry it has (arrays, linear algebra, random generators, typed containers,
    datetimes...), which is what compiling needs and what loading machine code does not. Its linear
    algebra module imports ``scipy.linalg`` on import (a check that BLAS is there), so the refresh
    cost a process that only loads kernels 0.35-0.37 s of CPU (measured on the 2-core AMD EPYC of
    docs/performance.md), a quarter of the start of an ``auvsim run`` or a sweep worker. What
    loading needs of it is numba's runtime (its ``NRT_*`` symbols, which the loaded code calls to
    allocate): ``rtsys.initialize``, as the refresh does first. numba's other symbols (its C helpers,
    the C math library, the exception types) are installed when its CPU target is created, and
    BLAS, where compiled code calls it, is imported by numba's C helper at its first call. A
    compile, the only thing that needs the registries, refreshes the target itself (numba's
    compiler does on every compile), so a process that loads some kernels and compiles others is
    as with numba's own load."""
    from numba.core.runtime import rtsys

    rtsys.initialize(target_context)
    with cache._guard_against_spurious_io_errors():
        return cache._load_overload(sig, target_context)


def lean_load_fits(caching) -> bool:
    """Whether this numba has the parts :func:`lean_load_overload` calls (else numba's own load)."""
    try:
        from numba.core.runtime import rtsys
    except ImportError:  # pragma: no cover - another numba
        return False
    return callable(getattr(rtsys, "initialize", None)) and hasattr(caching.Cache, "_guard_against_spurious_io_errors")


def under(path, root) -> bool:
    try:
        return Path(path).resolve().is_relative_to(Path(root).resolve())
    except (OSError, ValueError):
        return False


def guarded_cache_class(caching):
    """numba's ``FunctionCache`` whose files are digested when they lie under auvsim's cache root."""
    from .cachedir import cache_root

    digested = digested_file_class(caching)
    lean = lean_load_fits(caching)

    class GuardedFunctionCache(caching.FunctionCache):
        def __init__(self, py_func):
            super().__init__(py_func)
            root = cache_root()
            # a source under the root (a generated vehicle module; its cache may lie in NUMBA_CACHE_DIR),
            # or a cache under it
            if under(self._cache_path, root) or under(inspect.getfile(py_func), root):
                self._cache_file = digested(
                    self._cache_path, self._impl.filename_base, self._impl.locator.get_source_stamp()
                )

        def load_overload(self, sig, target_context):
            if lean and isinstance(self._cache_file, digested):
                return lean_load_overload(self, sig, target_context)
            return super().load_overload(sig, target_context)  # not auvsim's: as numba has it

        def _load_overload(self, sig, target_context):
            load = super()._load_overload
            if not isinstance(self._cache_file, digested):
                return load(sig, target_context)  # not auvsim's: as numba has it
            return loading_guarded(lambda: load(sig, target_context), self._cache_file)

    return GuardedFunctionCache


_GUARDED = None


def install_guard() -> bool:
    """Make numba's ``cache=True`` use :func:`guarded_cache_class`, for ``njit`` and ``cfunc`` alike
    (numba's ``dispatcher`` and ``ccallback`` modules each name the cache class they create; a cache
    outside auvsim's cache root is unchanged). Called when :mod:`auvsim.core.jit` is imported;
    idempotent. False if numba's internals are not the ones this was written for."""
    global _GUARDED
    try:
        from numba.core import caching, ccallback, dispatcher
    except ImportError:  # pragma: no cover
        return False
    if not hasattr(caching, "IndexDataCacheFile"):
        return False  # pragma: no cover - another numba
    for module in (dispatcher, ccallback):
        current = getattr(module, "FunctionCache", None)
        if current is not caching.FunctionCache and not getattr(current, "_auvsim_guarded", False):
            return False  # pragma: no cover - another numba, or another patch of it
    if _GUARDED is None:
        _GUARDED = guarded_cache_class(caching)
        _GUARDED._auvsim_guarded = True
    dispatcher.FunctionCache = ccallback.FunctionCache = _GUARDED
    return True
