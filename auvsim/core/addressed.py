"""A run's arrays reached by address: one kernel argument carries any number of them.

numba's dispatch converts each array argument of a Python-to-kernel call on every call (about
0.09 us an array on the 2-core machine, against 0.04 us a number; a tuple of arrays costs more than
its arrays apart). The control step's two kernels take some fifteen arrays that belong to the run
and stay where they are for its whole length (the arenas of the filter, the controller, its QP and
the trajectory, their slot tables, the models' parameters). :class:`ArrayTable` writes their
addresses and shapes once into one int64 table; inside a kernel :func:`f64`, :func:`i64`, ... make
the array of a row again (numba's ``carray`` on the address: a view, nothing allocated, the same
array type as the one passed by value, so the kernels it is given to are the same compilations).

The table keeps a reference to every array it holds, so none is freed while the table lives; an
array must be C-contiguous and must not be replaced by its owner while the table is used (a row
holds the address, not the attribute). Pure Python (``AUVSIM_NUMBA=0``) makes the same views
with ``numpy.ctypeslib``.
"""

from __future__ import annotations

import ctypes

import numpy as np

from .jit import COMPILED, kernel

# the dtype of each reader, as the table checks it
_DTYPES = {"f64": np.float64, "i64": np.int64, "i32": np.int32, "i16": np.int16, "i8": np.int8}


class ArrayTable:
    """The (k, 3) int64 table ``(address, d0, d1)`` of ``arrays`` (1-d: ``d1 = 1``), with the
    arrays kept alive beside it. ``kinds`` names each row's reader (``"f64"``, ``"i64"``, ``"i32"``,
    ``"i16"``, ``"i8"``) and is checked against the array's dtype; every array must be C-contiguous."""

    def __init__(self, arrays, kinds):
        arrays, kinds = tuple(arrays), tuple(kinds)
        if len(arrays) != len(kinds):
            raise ValueError(f"ArrayTable: {len(arrays)} arrays, {len(kinds)} kinds")
        self.arrays = arrays  # kept: the table holds their addresses
        self.table = np.zeros((max(len(arrays), 1), 3), dtype=np.int64)
        for j, (a, kind) in enumerate(zip(arrays, kinds)):
            if a.dtype != _DTYPES[kind] or a.ndim > 2 or not a.flags.c_contiguous:
                raise ValueError(
                    f"ArrayTable row {j}: a C-contiguous {kind} array of at most 2 dimensions is needed, "
                    f"got {a.dtype}, shape {a.shape}, C-contiguous {a.flags.c_contiguous}"
                )
            self.table[j, 0] = a.ctypes.data
            self.table[j, 1] = a.shape[0] if a.ndim > 0 else 1
            self.table[j, 2] = a.shape[1] if a.ndim == 2 else 1

    @classmethod
    def of(cls, arrays: dict, rows: dict) -> ArrayTable:
        """The table of ``arrays`` (name -> array) in the order of ``rows`` (name -> reader kind)."""
        return cls((arrays[name] for name in rows), rows.values())


if COMPILED:  # pragma: no cover - exercised where numba is installed (always, with the test extras)
    from numba import carray, types
    from numba.extending import intrinsic

    def _pointer_of(dtype):
        @intrinsic
        def pointer(typingctx, address):
            """The int64 ``address`` as a pointer to ``dtype`` (numba's code generation)."""
            if not isinstance(address, types.Integer):
                return None
            ptr = types.CPointer(dtype)

            def codegen(context, builder, signature, args):
                return builder.inttoptr(args[0], context.get_value_type(ptr))

            return ptr(address), codegen

        return pointer

    _pf64, _pi64, _pi32, _pi16, _pi8 = (
        _pointer_of(t) for t in (types.float64, types.int64, types.int32, types.int16, types.int8)
    )
else:  # pragma: no cover - the pure-Python path

    def _ctypes_pointer(ctype):
        return lambda address: ctypes.cast(int(address), ctypes.POINTER(ctype))

    _pf64, _pi64, _pi32, _pi16, _pi8 = (
        _ctypes_pointer(t) for t in (ctypes.c_double, ctypes.c_int64, ctypes.c_int32, ctypes.c_int16, ctypes.c_int8)
    )

    def carray(pointer, shape):
        """numba's ``carray`` as numpy spells it."""
        return np.ctypeslib.as_array(pointer, shape)


@kernel(inline=True)
def f64(T, j):
    """The 1-d float64 array of row ``j`` of an :class:`ArrayTable`'s table ``T``."""
    return carray(_pf64(T[j, 0]), (T[j, 1],))


@kernel(inline=True)
def f64_2(T, j):
    """The 2-d (C order) float64 array of row ``j``."""
    return carray(_pf64(T[j, 0]), (T[j, 1], T[j, 2]))


@kernel(inline=True)
def i64(T, j):
    """The 1-d int64 array of row ``j``."""
    return carray(_pi64(T[j, 0]), (T[j, 1],))


@kernel(inline=True)
def i64_2(T, j):
    """The 2-d (C order) int64 array of row ``j`` (an arena's slot table)."""
    return carray(_pi64(T[j, 0]), (T[j, 1], T[j, 2]))


@kernel(inline=True)
def i32(T, j):
    """The 1-d int32 array of row ``j``."""
    return carray(_pi32(T[j, 0]), (T[j, 1],))


@kernel(inline=True)
def i16(T, j):
    """The 1-d int16 array of row ``j``."""
    return carray(_pi16(T[j, 0]), (T[j, 1],))


@kernel(inline=True)
def i8(T, j):
    """The 1-d int8 array of row ``j``."""
    return carray(_pi8(T[j, 0]), (T[j, 1],))
