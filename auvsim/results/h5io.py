"""Writing HDF5 files so that a full disk is an error, not a crash.

Through HDF5's own POSIX driver a failed ``write(2)`` (ENOSPC on a full disk)
leaves the library's metadata cache dirty: h5py then prints an "Exception
ignored" traceback for every object it deallocates and the interpreter can
segfault at exit (measured on a 1 MB tmpfs: exit 139 in ``File.close`` after a
sweep case). Every file auvsim writes is therefore opened through h5py's
file-object driver on an *unbuffered* Python file: each write HDF5 makes is
one ``FileIO.write`` call, a full disk is an ordinary ``OSError``, and the file
can be closed afterwards. Readers keep the default driver (nothing is written).

The error is remembered, not raised inside HDF5's call: h5py's driver leaves a
raised exception set while HDF5 goes on writing the other entries of the same
flush, so the next call into Python failed with ``SystemError ... returned a
result with an exception set``, objects deallocated then printed "Exception
ignored" and the garbage collector segfaulted later (measured: a summary-only
sweep whose disk filled in the flush of a batch of rows: the table's chunk
failed first, then the metadata). HDF5 is told every write succeeded; once one
has failed, the rest are not attempted (the file is lost anyway), and
:func:`close` raises the first failure, as does a caller that checks
:func:`write_error` after a flush.
"""

from __future__ import annotations

import contextlib
import errno
from pathlib import Path

_RAW = {}  # id(h5py.File) -> the _Raw file under it


class _Raw:
    """An unbuffered file that remembers the first error of a write and reports success to HDF5
    (see the module's notes): :func:`close` and :func:`write_error` give the error."""

    def __init__(self, path: Path, mode: str):
        self._f = open(path, mode, buffering=0)  # noqa: SIM115 (closed by close())
        self.error: OSError | None = None

    def write(self, data) -> int:
        """Write all of ``data`` (a short write is retried); after a failed write nothing more is
        written. Never raises into HDF5."""
        view = memoryview(data)
        if self.error is not None:
            return view.nbytes
        try:
            done = 0
            while done < view.nbytes:
                done += self._f.write(view[done:])
            return done
        except OSError as exc:
            self.error = exc
            return view.nbytes

    def truncate(self, size=None) -> int:
        """Truncate (or extend) the file; a failure is remembered (see :meth:`write`)."""
        if self.error is not None:
            return size if size is not None else self._f.tell()
        try:
            return self._f.truncate(size)
        except OSError as exc:
            self.error = exc
            return size if size is not None else self._f.tell()

    def flush(self) -> None:
        """Nothing is buffered."""

    def __getattr__(self, name):
        return getattr(self._f, name)


def open_write(path: Path, mode: str = "w", userblock_size: int = 0):
    """An ``h5py.File`` on ``path`` for writing: ``mode`` ``"w"`` (create or truncate) or ``"r+"``
    (an existing file); ``userblock_size`` (``"w"`` only): bytes kept free at the start of the file,
    which HDF5 never writes (a sweep's journal signs its case files there). Close it with
    :func:`close` (or use :func:`writing`)."""
    import h5py

    if mode not in ("w", "r+"):
        raise ValueError(f"mode must be 'w' or 'r+', not {mode!r}")
    raw = _Raw(path, "w+b" if mode == "w" else "r+b")
    try:
        f = h5py.File(raw, mode, **({"userblock_size": userblock_size} if userblock_size else {}))
    except BaseException:
        raw.close()
        raise
    _RAW[id(f)] = raw
    return f


def close(f) -> None:
    """Close a file opened by :func:`open_write` and the file under it. The first failure of the
    final flush (a full disk) is raised as ``OSError`` after everything is closed."""
    raw = _RAW.pop(id(f), None)
    first = None
    for _ in range(3):  # after a failed flush HDF5 gives up on the dirty entries and closes
        try:
            f.close()
            break
        except Exception as exc:  # noqa: BLE001 (h5py's driver may surface any type; the write's error wins)
            first = first or exc
    if raw is not None:
        raw.close()  # unbuffered: nothing left to flush, cannot fail on a full disk
        first = raw.error or first
    if first is not None:
        raise as_oserror(first) from None


@contextlib.contextmanager
def writing(path: Path, mode: str = "w", userblock_size: int = 0):
    """``with writing(path) as f:`` an ``h5py.File`` opened by :func:`open_write`, closed on exit
    (also when the body raised; the body's exception wins)."""
    f = open_write(path, mode, userblock_size)
    try:
        yield f
    except BaseException as exc:
        failed = write_error(f)
        with contextlib.suppress(OSError):
            close(f)
        if failed is not None and not isinstance(exc, (OSError, KeyboardInterrupt)):
            raise failed from None  # h5py surfaced a failed write as another type
        raise
    close(f)


def write_error(f) -> OSError | None:
    """The first failed write under ``f`` (opened by :func:`open_write`), if any: check it after a
    flush, since HDF5 itself is never told (see the module's notes)."""
    raw = _RAW.get(id(f))
    return raw.error if raw is not None else None


def as_oserror(exc: BaseException) -> OSError:
    """An ``OSError`` for a write failure h5py raised as ``RuntimeError`` (keeps ENOSPC's errno)."""
    if isinstance(exc, OSError):
        return exc
    text = str(exc)
    if "errno = 28" in text or "No space left" in text:
        return OSError(errno.ENOSPC, "No space left on device")
    return OSError(errno.EIO, text.splitlines()[0] if text else type(exc).__name__)


_ATTR_TYPES: dict = {}  # numpy dtype -> (file type, memory type), as h5py's attrs.create makes them
_FAST_ATTR = (float, int, bool, str)


def put_attrs(obj, values: dict) -> None:
    """``obj.attrs[k] = v`` for every item, with the same HDF5 types and values as h5py's, in
    less than half the time (h5py's high-level ``attrs.create`` costs about 100 us an
    attribute; a case's summary has 38, measured 3.4 ms through ``attrs`` and 1.4 ms here).
    Numbers, booleans and text take the low-level path (the types cached by dtype); anything
    else, or a name already present, goes through ``obj.attrs``."""
    import numpy as np
    from h5py import h5a, h5s, h5t, string_dtype

    text = string_dtype()
    space = None
    oid = obj.id
    for k, v in values.items():
        name = k.encode()
        if (
            type(v) not in _FAST_ATTR
            and not isinstance(v, (np.floating, np.integer, np.bool_))
            or h5a.exists(oid, name)
        ):
            obj.attrs[k] = v
            continue
        a = np.array(v, dtype=text) if type(v) is str else np.asarray(v)
        types = _ATTR_TYPES.get(a.dtype)
        if types is None:
            types = _ATTR_TYPES[a.dtype] = (h5t.py_create(a.dtype, logical=True), h5t.py_create(a.dtype))
        if space is None:
            space = h5s.create(h5s.SCALAR)
        h5a.create(oid, name, types[0], space).write(a, mtype=types[1])
